"""Model validation: modal table, explicit model vs derivation, errata, energy, mode convergence.

Checks (each one a line of the "checks" table; the study succeeds when all pass):

* the clamped-mass modal table reproduces the published one (De Luca & Siciliano 1991) to the
  printed digits (benchmark arm only);
* the explicit model's B(q) and h(q, qd) agree with the independent Lagrangian derivation on
  random states to round-off (max relative error below ``MODEL_TOL``);
* a free, undamped simulation conserves energy (relative drift below ``ENERGY_TOL``, from the
  integrator tolerance ``rtol = 1e-10``);
* with torques, the energy change equals the work of the joint torques (power balance), the work
  being summed exactly over the zero-order-hold intervals.

It also tabulates the coefficient errata and how the arm's coupled natural frequencies converge
as the number of assumed modes per link grows from 1 to 4.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from flexcontrol.studies.setup import undamped
from flexcontrol.viz.plotting import STYLES, figure_legend, pyplot, style_at
from flexcontrol.studies.framework import StudyResult, run_cases, save_figure_pair, save_npz, save_table_csv

NAME = "model-validation"
TITLE = "Model validation"
SWEEPS = True  # its cases spread over the pool (flexcontrol.studies.batch)
QUICK_COST = 2.0  # the quick variant, serial in one worker of `study all --quick`

#: Seed of the random states of the model-vs-derivation comparison.
SEED = 20240601
#: Relative agreement of explicit model and derivation (round-off of O(100) flops in float64).
MODEL_TOL = 1e-10
#: Relative energy drift allowed with rtol = 1e-10 over the simulated span.
ENERGY_TOL = 1e-7
#: Relative power-balance residual allowed (same integrator tolerance).
POWER_TOL = 1e-6
RTOL, ATOL = 1e-10, 1e-12

#: The published modal data of the benchmark arm, as printed (3 significant digits).
#: Keys: (link, mode) -> quantity -> printed text.
PUBLISHED = {
    (1, 1): {"f": "0.48", "phi_e": "0.186", "dphi_e": "0.657", "v": "0.007", "w": "0.002"},
    (1, 2): {"f": "1.80", "phi_e": "0.215", "dphi_e": "-0.560", "v": "0.013", "w": "0.004"},
    (2, 1): {"f": "2.18", "phi_e": "0.883", "dphi_e": "2.641", "v": "0.033", "w": "0.012"},
    (2, 2): {"f": "15.91", "phi_e": "-0.069", "dphi_e": "-10.853", "v": "0.054", "w": "0.016"},
}
QUANTITIES = (("f", "f (Hz)"), ("phi_e", "φₑ (-)"), ("dphi_e", "φ′ₑ (1/m)"), ("v", "v (kg)"),
              ("w", "w (kg m)"))


def at_printed_precision(value: float, printed: str) -> str:
    """``value`` rounded to as many decimals as ``printed`` shows.

    >>> at_printed_precision(15.91451, "15.91"), at_printed_precision(-0.0693, "-0.069")
    ('15.91', '-0.069')
    """
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    text = f"{value:.{decimals}f}"
    return "0" + text[2:] if text.startswith("-0") and float(text) == 0 else text


def is_benchmark(p) -> bool:
    """True if ``p`` has the benchmark arm's link and tip-load values (mode count aside)."""
    from flexcontrol import ArmParameters

    ref = ArmParameters.from_preset("deluca-siciliano-1991")
    vals = lambda a: [a.link1.length, a.link1.density, a.link1.flexural_rigidity, a.link2.length,
                      a.link2.density, a.link2.flexural_rigidity, *a.tip_loads(1), *a.tip_loads(2)]
    return all(math.isclose(x, y, rel_tol=1e-12) for x, y in zip(vals(p), vals(ref)))


def _modal_value(modes, q: str, j: int) -> float:
    return float({"f": modes.frequency_hz, "phi_e": modes.phi_e, "dphi_e": modes.dphi_e, "v": modes.v,
                  "w": modes.w}[q][j])


def modal_comparison(arm) -> tuple[dict, int, int]:
    """The modal table against :data:`PUBLISHED`: (table, entries matched, entries compared)."""
    bench = is_benchmark(arm.parameters)
    rows, matched, compared = [], 0, 0
    for (i, j), pub in PUBLISHED.items():
        modes = arm.modes[i - 1]
        if j > modes.n:
            continue
        for q, label in QUANTITIES:
            val = _modal_value(modes, q, j - 1)
            shown = at_printed_precision(val, pub[q])
            if bench:
                ok = shown == pub[q]
                matched += ok
                compared += 1
                rows.append([i, j, label, f"{val:.6g}", shown, pub[q], "yes" if ok else "NO"])
            else:
                rows.append([i, j, label, f"{val:.6g}", shown, "-", "n/a"])
    table = {"title": "Modal table against the published values (printed precision)",
             "columns": ["link", "mode", "quantity", "computed", "rounded", "published", "match"], "rows": rows}
    return table, matched, compared


def random_states(n: int, nq: int, seed: int = SEED):
    """Random (q, qd): joints uniform in [-pi, pi], deflections in [-0.02, 0.02] m, rates N(0, 2)."""
    rng = np.random.default_rng(seed)
    q = np.empty((n, nq))
    q[:, :2] = rng.uniform(-np.pi, np.pi, (n, 2))
    q[:, 2:] = rng.uniform(-0.02, 0.02, (n, nq - 2))
    qd = rng.normal(scale=2.0, size=(n, nq))
    return q, qd


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """Max over states of max|a - b| / max|b| (per state)."""
    axes = tuple(range(1, a.ndim))
    num = np.max(np.abs(a - b), axis=axes)
    den = np.maximum(np.max(np.abs(b), axis=axes), np.finfo(float).tiny)
    return float(np.max(num / den))


def derivation_comparison(arm, n_states: int) -> dict:
    """Max relative error of B and h (explicit model and published list vs derivation)."""
    from flexcontrol.model import equations
    from flexcontrol.model.coefficients import published_coefficients
    from flexcontrol.model.derivation import LagrangianModel

    q, qd = random_states(n_states, arm.nq)
    der = LagrangianModel(arm.parameters, arm.modes)
    Bd, hd = der.mass_matrix(q), der.bias_forces(q, qd)
    out = {"n_states": n_states, "B_rel_err": _rel_err(arm.mass_matrix(q), Bd),
           "h_rel_err": _rel_err(arm.bias_forces(q, qd), hd)}
    if arm.explicit:
        pub = published_coefficients(arm.parameters, arm.modes)
        hp = np.stack(np.broadcast_arrays(*equations.bias_entries(pub, q, qd, equations.NUMPY)), axis=-1)
        out["h_rel_err_published"] = _rel_err(hp, hd)
    return out


def errata_table(arm) -> dict:
    """The corrected coefficients: printed form, corrected form and values on this arm."""
    from flexcontrol.model.coefficients import CORRECTIONS, model_coefficients, published_coefficients

    rows = []
    pub = published_coefficients(arm.parameters, arm.modes) if arm.explicit else {}
    cor = model_coefficients(arm.parameters, arm.modes) if arm.explicit else {}
    for name, c in CORRECTIONS.items():
        rows.append([name, c.published, c.corrected,
                     f"{pub[name]:.5g}" if pub else "-", f"{cor[name]:.5g}" if cor else "-"])
    return {"title": "Errata: coefficients corrected against the independent derivation",
            "columns": ["coefficient", "published", "corrected", "published value", "corrected value"],
            "rows": rows}


def energy_checks(arm, duration: float):
    """Free motion (u = 0, D = 0) energy drift and power balance under bang-bang torques."""
    from flexcontrol import simulate

    a = undamped(arm)
    nq = a.nq
    q0 = np.zeros(nq)
    q0[2:] = 0.005
    qd0 = np.zeros(nq)
    qd0[:2] = (1.0, -2.0)
    free = simulate(a, q0, qd0, duration=duration, rtol=RTOL, atol=ATOL, torque_limit=False)
    drift = float(np.max(np.abs(free.energy - free.energy[0])) / free.energy[0])
    forced = simulate(a, np.zeros(nq), duration=duration, torque=f"pulse:0.1,0.05,{duration / 4:g}",
                      rtol=RTOL, atol=ATOL, torque_limit=False)
    # u is held on each interval, so the work is exact: W = sum u_k . (theta_{k+1} - theta_k)
    work = np.concatenate([[0.0], np.cumsum(np.sum(forced.u[:-1] * np.diff(forced.q[:, :2], axis=0), axis=1))])
    dE = forced.energy - forced.energy[0]
    resid = float(np.max(np.abs(dE - work)) / max(np.max(np.abs(work)), np.finfo(float).tiny))
    return free, forced, work, drift, resid


def convergence_case(case: dict) -> dict:
    """Frequencies of an arm with ``case["modes"]`` modes per link (run in a worker process).

    Returns the links' clamped-mass frequencies and the coupled arm's natural frequencies at
    q = 0 with the joints locked and with the joints free (rigid-body zeros removed), Hz.
    """
    import scipy.linalg

    from flexcontrol import Arm
    from flexcontrol import ArmParameters

    n = int(case["modes"])
    p = ArmParameters.from_dict(case["parameters"])
    p = dataclasses.replace(p, link1=dataclasses.replace(p.link1, modes=n, damping=()),
                            link2=dataclasses.replace(p.link2, modes=n, damping=()))
    arm = Arm(p)
    B = arm.mass_matrix(np.zeros(arm.nq))
    K = arm.stiffness_matrix
    locked = scipy.linalg.eigh(K[2:, 2:], B[2:, 2:], eigvals_only=True)
    free = scipy.linalg.eigh(K, B, eigvals_only=True)[2:]
    hz = lambda ev: [float(math.sqrt(max(e, 0.0)) / (2 * math.pi)) for e in np.sort(ev)]
    return {"modes": n, "link1_hz": arm.modes[0].frequency_hz.tolist(), "link2_hz": arm.modes[1].frequency_hz.tolist(),
            "locked_hz": hz(locked), "free_hz": hz(free)}


def _fmt(x):
    return "-" if x is None else f"{x:.5g}"


def convergence_table(results: list[dict], n_show: int = 4) -> dict:
    rows = []
    for r in results:
        lk = r["locked_hz"] + [None] * n_show
        fr = r["free_hz"] + [None] * n_show
        rows.append([r["modes"], *(_fmt(v) for v in lk[:n_show]), *(_fmt(v) for v in fr[:n_show])])
    cols = ["modes per link"] + [f"locked f{k + 1} (Hz)" for k in range(n_show)] + [
        f"free f{k + 1} (Hz)" for k in range(n_show)]
    return {"title": "Coupled natural frequencies of the arm at q = 0 against the number of modes per link",
            "columns": cols, "rows": rows}



def mode_shape_figure(arm):
    """Clamped-mass mode shapes of both links (dashed: modes beyond the model's count); one legend below."""
    from flexcontrol.model.modes import clamped_mass_modes

    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(6.7, 3.1), layout="constrained", sharey=True)
    p = arm.parameters
    freqs = []
    for i, (ax, link) in enumerate(zip(axes, p.links), start=1):
        m, j = p.tip_loads(i)
        modes = clamped_mass_modes(link.length, link.density, link.flexural_rigidity, m, j, max(4, link.modes))
        x = np.linspace(0.0, link.length, 201)
        shapes = modes.shape(x)
        freqs.append(modes.frequency_hz)
        for k in range(modes.n):  # marker and colour: the mode; solid: modelled, dotted: not
            ax.plot(x, shapes[k], **(style_at(k) | {"linestyle": "-" if k < link.modes else ":"}), label=f"mode {k + 1}")
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set(xlabel=f"position along link {i}, x (m)",
               title=f"link {i}: tip mass {m:.3g} kg, tip inertia {j:.3g} kg m$^2$")
    axes[0].set_ylabel(r"mode shape $\phi_{ij}(x)$ (-)")
    leg = figure_legend(fig, axes[:1], ncol=2)
    n = min(len(f) for f in freqs)
    for k, text in enumerate(leg.get_texts()[:n]):
        text.set_text(f"mode {k + 1}: " + ", ".join(f"{f[k]:.3g} Hz (link {i + 1})" for i, f in enumerate(freqs)))
    return fig


def energy_figure(free, forced, work):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(6.7, 2.8), layout="constrained")
    e0 = free.energy[0]
    axes[0].plot(free.t, (free.energy - e0) / e0, color=style_at(0)["color"], lw=0.9)
    axes[0].set(xlabel="time (s)", ylabel=r"$(E - E_0)/E_0$ (-)", title="free motion, u = 0, D = 0")
    axes[1].plot(forced.t, 1e3 * (forced.energy - forced.energy[0]), label=r"energy change $E - E_0$",
                 **style_at(0, markers=False))
    axes[1].plot(forced.t, 1e3 * work, label=r"work of the torques $\int \dot\theta^T u\,dt$",
                 **style_at(1, markers=False))
    axes[1].set(xlabel="time (s)", ylabel="energy (mJ)", title="bang-bang torques: power balance")
    figure_legend(fig, ncol=2)
    return fig


def convergence_figure(results: list[dict]):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(6.7, 2.9), layout="constrained", sharey=True)
    ns = [r["modes"] for r in results]
    for ax, key, title in ((axes[0], "locked_hz", "joints locked"), (axes[1], "free_hz", "joints free")):
        for k in range(4):
            pts = [(r["modes"], r[key][k]) for r in results if len(r[key]) > k]
            if pts:
                ax.plot(*zip(*pts), **style_at(k, markers=False), marker=STYLES[k][2], ms=4, mfc="none",
                        label=f"arm mode {k + 1}")
        ax.set(xlabel="assumed modes per link", yscale="log", title=title, xticks=ns)
        ax.grid(True, alpha=0.3, which="both")
    axes[0].set_ylabel("natural frequency (Hz)")
    figure_legend(fig)
    return fig


def _tables_and_checks(arm, out_dir: Path, n_states: int, acc: dict) -> dict:
    """Modal table, explicit model against the derivation, errata: tables, checks and metrics into ``acc``."""
    modal, matched, compared = modal_comparison(arm)
    modal["id"] = "modal"
    acc["tables"].append(modal)
    acc["metrics"].update(modal_entries_compared=compared, modal_entries_matched=matched)
    if compared:
        acc["checks"].append(("modal table matches the published one to the printed digits", matched == compared,
                              f"{matched}/{compared} entries"))
    acc["data"].append(save_table_csv(modal, out_dir / "modal_table.csv"))
    cmp = derivation_comparison(arm, n_states)
    acc["metrics"].update(derivation_states=n_states, B_max_rel_err=cmp["B_rel_err"], h_max_rel_err=cmp["h_rel_err"])
    if "h_rel_err_published" in cmp:
        acc["metrics"]["h_max_rel_err_published_coefficients"] = cmp["h_rel_err_published"]
    acc["checks"].append(("B(q) of the model equals the derivation's", cmp["B_rel_err"] < MODEL_TOL,
                          f"max rel. error {cmp['B_rel_err']:.2e} < {MODEL_TOL:g}"))
    acc["checks"].append(("h(q, qd) of the model equals the derivation's", cmp["h_rel_err"] < MODEL_TOL,
                          f"max rel. error {cmp['h_rel_err']:.2e} < {MODEL_TOL:g}"))
    errata = errata_table(arm)
    errata["id"] = "errata"
    acc["tables"].append(errata)
    acc["data"].append(save_table_csv(errata, out_dir / "errata.csv"))
    return {"matched": matched, "compared": compared, "cmp": cmp}


def _energy(arm, out_dir: Path, duration: float, acc: dict):
    free, forced, work, drift, resid = energy_checks(arm, duration)
    acc["metrics"].update(energy_drift_rel=drift, power_balance_residual_rel=resid, energy_check_duration_s=duration)
    acc["checks"].append(("free undamped motion conserves energy", free.success and drift < ENERGY_TOL,
                          f"max |E - E0|/E0 = {drift:.2e} < {ENERGY_TOL:g} over {duration:g} s"))
    acc["checks"].append(("energy change equals the torques' work", forced.success and resid < POWER_TOL,
                          f"max |dE - W|/max|W| = {resid:.2e} < {POWER_TOL:g}"))
    acc["data"].append(save_npz(out_dir / "energy.npz", t=free.t, energy_free=free.energy, t_forced=forced.t,
                                energy_forced=forced.energy, work=work, u=forced.u))
    return free, forced, work, drift, resid


def _convergence(arm, out_dir: Path, max_modes: int, progress, acc: dict) -> list:
    cases = [{"parameters": arm.parameters.to_dict(), "modes": n} for n in range(1, max_modes + 1)]
    conv = run_cases(cases, convergence_case, out_dir=out_dir / "cases", progress=progress, label="mode convergence")
    ctab = convergence_table(conv)
    ctab["id"] = "convergence"
    acc["tables"].append(ctab)
    acc["data"].append(save_table_csv(ctab, out_dir / "convergence.csv"))
    last, prev = conv[-1], conv[-2]
    for key in ("locked_hz", "free_hz"):
        k = min(2, len(prev[key]))
        change = max(abs(last[key][i] - prev[key][i]) / prev[key][i] for i in range(k))
        acc["metrics"][f"{key[:-3]}_f1_f2_change_last_step_rel"] = change
    acc["metrics"]["link_frequency_spread_rel"] = max(
        abs(r[f"link{i}_hz"][0] - conv[0][f"link{i}_hz"][0]) / conv[0][f"link{i}_hz"][0] for r in conv for i in (1, 2))
    return conv


def _text(arm, r: dict, m: dict, duration: float, max_modes: int) -> tuple[str, list]:
    cmp, matched, compared = r["cmp"], r["matched"], r["compared"]
    f = ", ".join(f"{x:.3g}" for md in arm.modes for x in md.frequency_hz)
    summary = "\n\n".join([
        f"The clamped-mass modes of the arm (link frequencies {f} Hz) "
        + (f"reproduce {matched} of the {compared} entries of the published modal table at the printed precision."
           if compared else "are tabulated; the arm is not the benchmark arm, so there is no published table to compare."),
        f"On {m['derivation_states']} random states the explicit model agrees with the independent Lagrangian derivation "
        f"to a maximum relative error of {cmp['B_rel_err']:.1e} (inertia matrix B) and {cmp['h_rel_err']:.1e} "
        "(bias forces h)"
        + (f"; the coefficient list exactly as printed, without the errata, misses h by up to "
           f"{cmp['h_rel_err_published']:.1e} (relative)." if "h_rel_err_published" in cmp else "."),
        f"A free undamped simulation over {duration:g} s (rtol {RTOL:g}) keeps the energy to a relative drift of "
        f"{m['energy_drift_rel']:.1e}; under bang-bang torques the energy change equals the torques' work to "
        f"{m['power_balance_residual_rel']:.1e}.",
        "The links' clamped-mass frequencies are exact eigenvalues of each link with its tip load and do not "
        "change with the number of modes; the coupled arm's frequencies (joints locked or free, at q = 0) "
        f"converge as modes are added: the first two change by {m['locked_f1_f2_change_last_step_rel']:.1e} "
        f"(locked) and {m['free_f1_f2_change_last_step_rel']:.1e} (free) from {max_modes - 1} to "
        f"{max_modes} modes per link.",
    ])
    findings = [{"text": f"The explicit model, with the corrected coefficients, equals the independent derivation to "
                         f"{max(cmp['B_rel_err'], cmp['h_rel_err']):.1e} (relative) on {m['derivation_states']} random "
                         "states" + (f"; the coefficients as printed miss h by up to {cmp['h_rel_err_published']:.2g}"
                                     if "h_rel_err_published" in cmp else ""),
                 "refs": ["checks", "errata"], "headline": True},
                {"text": f"Energy is conserved to {m['energy_drift_rel']:.1e} in free motion and balances the torques' "
                         f"work to {m['power_balance_residual_rel']:.1e}", "refs": ["checks", "energy"]}]
    if compared:
        findings.insert(0, {"text": f"The computed modal table reproduces {matched} of the {compared} published entries "
                                    "to their printed digits", "refs": ["modal"]})
    return summary, findings


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Run the model validation (see the module docstring) and write its files to ``out_dir``."""
    out_dir = Path(out_dir)
    acc = {"checks": [], "tables": [], "data": [], "metrics": {}}
    progress(0, 4, "modal table, derivation, errata")
    r = _tables_and_checks(arm, out_dir, 200 if quick else 2000, acc)
    progress(1, 4, "energy and power balance")
    duration = 3.0 if quick else 10.0
    free, forced, work, _, _ = _energy(arm, out_dir, duration, acc)
    progress(2, 4, "mode convergence")
    max_modes = 3 if quick else 4
    conv = _convergence(arm, out_dir, max_modes, progress, acc)
    progress(3, 4, "figures")
    figures = [*save_figure_pair(mode_shape_figure(arm), out_dir, "mode_shapes"),
               *save_figure_pair(energy_figure(free, forced, work), out_dir, "energy"),
               *save_figure_pair(convergence_figure(conv), out_dir, "convergence")]
    progress(4, 4, "done")
    checks = acc["checks"]
    tables = [{"id": "checks", "title": "Checks of the model", "columns": ["check", "passed", "detail"],
               "rows": [[c, "yes" if ok else "NO", d] for c, ok, d in checks]}] + acc["tables"]
    failed = [c for c, ok, _ in checks if not ok]
    summary, findings = _text(arm, r, acc["metrics"], duration, max_modes)
    n_model = ", ".join(str(lk.modes) for lk in arm.parameters.links)
    captions = {"mode_shapes": "Clamped-mass mode shapes of both links (normalised in the kinetic-energy inner product); "
                               f"solid: the modes the model keeps ({n_model} per link), dotted: the next ones.",
                "energy": "Energy of a free undamped motion (drift) and, under bang-bang torques, the energy change "
                          "against the work of the torques.",
                "convergence": "Natural frequencies of the coupled arm (joints locked and free, q = 0) against the "
                               "number of assumed modes per link."}
    return StudyResult(
        name=NAME, title=TITLE, summary=summary, figures=figures, tables=tables, metrics=acc["metrics"],
        success=not failed, status="success" if not failed else "check-failed",
        message="all checks passed" if not failed else "failed: " + "; ".join(failed),
        seeds={"random_states": SEED}, data=acc["data"], captions=captions, findings=findings)


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
