"""Model fidelity at speed: the models with and without the links' axial shortening, and the
finite-element arm.

Three questions, on the built-in arm, each answered with the explicit model (the design model),
the exact model without the axial shortening of the links (``exact-no-shortening``: linear
kinematics along each link), the exact model with it (``exact``, the truth plant of every
evaluation) and, where the optional finite-element extra is installed, the finite-element arm
(``fem:N``, geometrically exact cable elements):

* **Steady rotation** (:func:`flexcontrol.linear.rotation.rotating_frequencies`): the flexible
  frequencies and growth rates about a steady shoulder rotation with the joints held, as the
  rate grows. Without shortening the first mode softens and diverges; with it, it stiffens.
* **Spin-up**: the straight arm driven by a constant shoulder torque ``SPIN_TORQUE`` from rest,
  elbow torque zero, for ``SPIN_DURATION`` s: the shoulder rate, the link-1 tip deflection and
  whether the model stays in its declared range.
* **Pulse**: the bang-bang manoeuvre of the model-validity study (``PULSE``, from
  ``theta2 = PULSE_THETA2``): the end-effector distance of each model from the exact model with
  more modes (and from the finite-element arm when available).
* **Spin-up beam** (Kane, Ryan & Banerjee, 1987; :mod:`flexcontrol.model.spinup_beam`): their
  10 m cantilever on a hub spun up to ``SpinupBeam().spin_rate`` along the prescribed profile,
  as the arm's link model with the shortening (stiffened) and without (linear), against the
  finite-element beam (:mod:`flexcontrol.model.fem_beam`, ``BEAM_ELEMENTS``; the full variant
  also with twice the elements, the convergence check): the tip deflection in the rotating frame.

The finite-element arm's flexible frequencies at rest with the joints held
(:func:`flexcontrol.model.fem_beam.held_frequencies`) stand beside the models' at Omega = 0 (the
rotating frequencies of the finite-element arm are not computed: Exudyn's eigen-analysis is about
an equilibrium, which a steady rotation is not in its inertial coordinates).

Checks: the model with shortening completes the spin-up and keeps its first flexible mode stable
over the rates of ``OMEGAS``; the model without it diverges in the steady-rotation analysis
within those rates (the defect the shortening removes); the linear spin-up beam diverges, and
the stiffened one follows the finite-element beam within twice ``(w/L)^2 |w|`` (the third-order
difference of their kinematics, ``w`` its largest tip deflection) when the extra is installed.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flexcontrol.studies.framework import StudyResult, save_figure_pair, save_npz
from flexcontrol.viz.plotting import figure_legend, pyplot, style_at

NAME = "model-fidelity"
TITLE = "Model fidelity at speed: axial shortening and the finite-element arm"
#: Relative cost, for the order in which `study all` starts the single studies (flexcontrol.studies.batch).
COST = 3.0

#: Shoulder rates of the steady-rotation analysis, rad/s.
OMEGAS = tuple(np.round(np.linspace(0.0, 8.0, 33), 6))
#: Spin-up: shoulder torque (N m), duration (s): (quick, full); modes per link of the plants.
SPIN_TORQUE = 0.25
SPIN_DURATION = (4.0, 8.0)
MODES = 3
#: Pulse: profile (N m, s), start elbow angle (rad), duration (s): (quick, full).
PULSE = "pulse:0.4,0,0.3"
PULSE_THETA2 = 1.5
PULSE_DURATION = (0.8, 1.5)
#: Finite-element plant: elements per link (quick, full).
FEM_ELEMENTS = (2, 4)
#: Spin-up beam: duration (s), modes of the assumed-modes beam, elements of the finite-element
#: beam: (quick, full) (the quick run passes the largest lag, at 6.8 s, and the linear beam's
#: divergence, at 9.2 s); the finite-element arm's elements for its held frequencies.
BEAM_DURATION = (10.0, 25.0)
BEAM_MODES = (3, 4)
BEAM_ELEMENTS = (8, 8)
HELD_ELEMENTS = 8
#: Model kinds in the order of tables and legends.
KINDS = ("explicit", "exact-no-shortening", "exact")


def _plants(arm) -> dict:
    from flexcontrol import Arm, plant_from_spec

    return {"explicit": Arm(arm.parameters),
            "exact-no-shortening": plant_from_spec(arm, f"exact-no-shortening:{MODES}"),
            "exact": plant_from_spec(arm, f"exact:{MODES}")}


def _fem(arm, quick):
    """The finite-element plant, or None with the reason when the extra is not installed."""
    from flexcontrol import plant_from_spec

    try:
        return plant_from_spec(arm, f"fem:{FEM_ELEMENTS[0 if quick else 1]}"), ""
    except ImportError:
        return None, "the finite-element extra (pip install 'flexcontrol[fem]') is not installed"


def rotation(arm) -> dict:
    from flexcontrol.linear.rotation import rotating_frequencies

    out = {}
    for kind, plant in _plants(arm).items():
        out[kind] = rotating_frequencies(plant, OMEGAS)
    return out


def beam_runs(quick: bool) -> dict:
    """The spin-up beam: linear and stiffened assumed modes, the finite-element beam (and, in the
    full variant, the finite-element beam with twice the elements); ``fem_note`` says why not."""
    from flexcontrol.model.spinup_beam import SpinupBeam, simulate_spinup

    i = 0 if quick else 1
    beam, T, n = SpinupBeam(), BEAM_DURATION[i], BEAM_MODES[i]
    out = {"beam": beam, "linear": simulate_spinup(beam, modes=n, shortening=False, duration=T),
           "stiffened": simulate_spinup(beam, modes=n, duration=T), "fem_note": ""}
    try:
        from flexcontrol.model.fem_beam import simulate_fem_spinup

        out["fem"] = simulate_fem_spinup(beam, elements=BEAM_ELEMENTS[i], duration=T)
        if not quick:
            out["fem-fine"] = simulate_fem_spinup(beam, elements=2 * BEAM_ELEMENTS[i], duration=T)
    except ImportError:
        out["fem_note"] = "the finite-element extra (pip install 'flexcontrol[fem]') is not installed"
    return out


def beam_difference(a, b) -> float:
    """The largest tip-deflection difference of two spin-up runs over their common samples, m."""
    n = min(len(a.t), len(b.t))
    return float(np.max(np.abs(a.tip_deflection[:n] - b.tip_deflection[:n])))


def beam_tolerance(S) -> float:
    """Twice the third-order estimate ``(w/L)^2 |w|`` at the finite-element beam's largest tip
    deflection ``w``, m: the assumed-modes kinematics are exact to second order in the
    deflection, the cables' exact (a spin-up half as fast lags half as much and the difference
    falls eightfold: ``tests/model/test_spinup_beam.py``)."""
    w = S["fem"].largest_deflection
    return 2.0 * (w / S["beam"].length) ** 2 * abs(w)


def held_frequencies(arm):
    """The finite-element arm's first flexible frequencies at rest, joints held, Hz (None
    without the extra)."""
    from flexcontrol import plant_from_spec

    try:
        from flexcontrol.model.fem_beam import held_frequencies as fem_held

        return fem_held(plant_from_spec(arm, f"fem:{HELD_ELEMENTS}"), 3)
    except ImportError:
        return None


def _divergence_rate(r) -> float:
    bad = np.flatnonzero(~r.stable)
    return float(r.omega[bad[0]]) if len(bad) else math.inf


def runs(arm, quick: bool) -> dict:
    """Spin-up and pulse trajectories of every model (and the finite-element arm)."""
    from flexcontrol import simulate

    i = 0 if quick else 1
    plants = _plants(arm)
    fem, why = _fem(arm, quick)
    if fem is not None:
        plants["fem"] = fem
    spin, pulse = {}, {}
    for kind, plant in plants.items():
        nq = plant.nq if kind != "fem" else plant.view.nq
        spin[kind] = simulate(plant, np.zeros(nq), duration=SPIN_DURATION[i], torque=f"const:{SPIN_TORQUE:g},0")
        q0 = np.zeros(nq)
        q0[1] = PULSE_THETA2
        pulse[kind] = simulate(plant, q0, duration=PULSE_DURATION[i], torque=PULSE)
    return {"spin": spin, "pulse": pulse, "fem_note": why, "plants": plants}


def _view(plant):
    return getattr(plant, "view", plant)


def rotation_figure(rot, held=None):
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(6.7, 2.8), layout="constrained")
    for k, kind in enumerate(KINDS):
        r = rot[kind]
        f = np.where(r.stable, r.frequencies_hz[:, 0], np.nan)
        ax[0].plot(r.omega, f, label=kind, **style_at(k, n=len(r.omega)))
        ax[1].plot(r.omega, np.maximum(r.growth, 0.0), label=kind, **style_at(k, n=len(r.omega)))
    if held is not None:
        ax[0].plot([0.0], [held[0]], label=f"fem:{HELD_ELEMENTS} (at rest)", linestyle="none", marker="*",
                   markersize=8, color=style_at(len(KINDS))["color"])
    ax[0].set(xlabel="shoulder rate Ω (rad/s)", ylabel="first flexible mode (Hz)")
    ax[1].set(xlabel="shoulder rate Ω (rad/s)", ylabel="growth rate (1/s)")
    for a in ax:
        a.grid(True, alpha=0.3)
    figure_legend(fig)
    return fig


def _tip_deflection(plant, tr):
    return 1e3 * np.asarray(_view(plant).tip_deflections(tr.q))[:, 0]


def spin_figure(R):
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(6.7, 2.8), layout="constrained")
    for k, (kind, tr) in enumerate(R["spin"].items()):
        ax[0].plot(tr.t, tr.qd[:, 0], label=kind, **style_at(k, n=len(tr.t)))
        ax[1].plot(tr.t, _tip_deflection(R["plants"][kind], tr), label=kind, **style_at(k, n=len(tr.t)))
    ax[0].set(xlabel="time (s)", ylabel="shoulder rate (rad/s)")
    ax[1].set(xlabel="time (s)", ylabel="link-1 tip deflection (mm)")
    for a in ax:
        a.grid(True, alpha=0.3)
    figure_legend(fig)
    return fig


def beam_figure(S):
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(6.7, 2.8), layout="constrained")
    runs_ = [(k, S[k]) for k in ("linear", "stiffened", "fem", "fem-fine") if k in S]
    for k, (_kind, r) in enumerate(runs_):
        ax[0].plot(r.t, r.tip_deflection, label=r.model, **style_at(k, n=len(r.t)))
    peak = abs(S["stiffened"].largest_deflection)
    ax[0].set(xlabel="time (s)", ylabel="tip deflection, rotating frame (m)", ylim=(-2.0 * peak, 0.5 * peak))
    if "fem" in S:
        for k, kind in ((1, "stiffened"), (3, "fem-fine")):
            if kind in S:
                a, b = S[kind], S["fem"]
                n = min(len(a.t), len(b.t))
                ax[1].plot(a.t[:n], 1e3 * (a.tip_deflection[:n] - b.tip_deflection[:n]), label=a.model,
                           **style_at(k, n=n))
        ax[1].set(ylabel=f"difference from {S['fem'].model} (mm)")
    ax[1].set(xlabel="time (s)")
    for a in ax:
        a.grid(True, alpha=0.3)
    figure_legend(fig)
    return fig


def pulse_errors(R) -> dict:
    """End-effector distance of every pulse run from the reference (the finite-element arm when
    available, else the exact model), mm, on the reference's time grid."""
    fem = R["pulse"].get("fem")
    ref_kind = "fem" if fem is not None and fem.success else "exact"
    ref = R["pulse"][ref_kind]
    out = {}
    for kind, tr in R["pulse"].items():
        if kind == ref_kind or not len(tr.t) > 1:
            continue
        n = min(len(tr.t), len(ref.t))
        out[kind] = (np.asarray(tr.t[:n]), 1e3 * np.linalg.norm(np.asarray(tr.tip[:n]) - np.asarray(ref.tip[:n]), axis=1))
    return {"reference": ref_kind, "errors": out}


def pulse_figure(P):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.7, 2.6), layout="constrained")
    for k, (kind, (t, e)) in enumerate(P["errors"].items()):
        ax.plot(t, e, label=kind, **style_at(KINDS.index(kind) if kind in KINDS else k, n=len(t)))
    ax.set(xlabel="time (s)", ylabel=f"end-effector distance from {P['reference']} (mm)", yscale="log")
    ax.grid(True, alpha=0.3, which="both")
    figure_legend(fig)
    return fig


def _beam_tables(S, rot, held) -> list[dict]:
    ref = S.get("fem")
    rows = [[r.model, r.status, f"{float(r.t[-1]):.2f}", f"{r.largest_deflection:.4f}",
             "—" if ref is None or r is ref or not r.success else f"{1e3 * beam_difference(r, ref):.2f}"]
            for r in (S[k] for k in ("linear", "stiffened", "fem", "fem-fine") if k in S)]
    b = S["beam"]
    rest = [[kind, *(f"{v:.6f}" for v in rot[kind].frequencies_hz[0, :3])] for kind in KINDS]
    if held is not None:
        rest.append([f"fem:{HELD_ELEMENTS}", *(f"{v:.6f}" for v in held)])
    return [
        {"id": "beam", "title": f"Spin-up beam (Kane, Ryan & Banerjee): L = {b.length:g} m, EI = {b.flexural_rigidity:g} "
                                f"N m², to {b.spin_rate:g} rad/s in {b.spin_time:g} s",
         "columns": ["model", "status", "end (s)", "largest tip deflection (m)",
                     f"largest difference from {ref.model if ref is not None else 'fem'} (mm)"], "rows": rows},
        {"id": "rest", "title": "Flexible frequencies at rest, joints held (θ = 0)",
         "columns": ["model", "f1 (Hz)", "f2 (Hz)", "f3 (Hz)"], "rows": rest},
    ]


def _beam_checks(S) -> list[tuple]:
    lin = S["linear"]
    checks = [("the linear spin-up beam diverges", lin.status == "diverged", f"{lin.status} at {float(lin.t[-1]):.2f} s")]
    if "fem" in S and S["fem"].success:
        d, tol = beam_difference(S["stiffened"], S["fem"]), beam_tolerance(S)
        checks.append(("the stiffened spin-up beam follows the finite-element beam", d <= tol,
                       f"largest difference {1e3 * d:.2f} mm (tolerance {1e3 * tol:.2f} mm)"))
    return checks


def _beam_metrics(S, held) -> dict:
    m = {"beam_largest_deflection_stiffened_m": S["stiffened"].largest_deflection,
         "beam_linear_end_s": float(S["linear"].t[-1])}
    if "fem" in S:
        m.update(beam_largest_deflection_fem_m=S["fem"].largest_deflection,
                 beam_difference_from_fem_m=beam_difference(S["stiffened"], S["fem"]), beam_tolerance_m=beam_tolerance(S))
    if held is not None:
        m["fem_held_first_hz"] = float(held[0])
    return m


def _beam_summary(S) -> str:
    lin, st = S["linear"], S["stiffened"]
    text = (f"The spin-up beam of Kane, Ryan & Banerjee: without the shortening it {lin.status} at "
            f"{float(lin.t[-1]):.2f} s ({lin.message}); with it the largest tip deflection is "
            f"{st.largest_deflection:.4f} m ({st.model}).")
    if "fem" in S:
        f = S["fem"]
        text += (f" The finite-element beam ({f.model}, {f.status}) lags at most {f.largest_deflection:.4f} m; the "
                 f"stiffened model differs from it by at most {1e3 * beam_difference(st, f):.2f} mm (tolerance "
                 f"{1e3 * beam_tolerance(S):.2f} mm, twice (w/L)²|w|).")
        if "fem-fine" in S:
            text += (f" With {S['fem-fine'].model} the finite-element beam moves by "
                     f"{1e3 * beam_difference(S['fem-fine'], f):.3f} mm.")
    else:
        text += f" Finite-element beam not run: {S['fem_note']}."
    return text


def _tables(rot, R, P) -> list[dict]:
    rows = []
    for kind in KINDS:
        r = rot[kind]
        at = {w: r.frequencies_hz[list(r.omega).index(w), 0] for w in (0.0, 4.0, 6.0)}
        div = _divergence_rate(r)
        rows.append([kind, *(f"{v:.3f}" if np.isfinite(v) and r.stable[list(r.omega).index(w)] else "unstable"
                             for w, v in at.items()), "none" if math.isinf(div) else f"{div:.2f}"])
    spin_rows = []
    for kind, tr in R["spin"].items():
        w = _tip_deflection(R["plants"][kind], tr)
        spin_rows.append([kind, tr.status, f"{float(tr.t[-1]):.2f}", f"{float(tr.qd[-1, 0]):.2f}",
                          f"{float(np.max(np.abs(w))):.1f}"])
    pulse_rows = [[kind, f"{float(e[min(len(e) - 1, np.searchsorted(t, 0.6))]):.3g}", f"{float(np.max(e)):.3g}",
                   R["pulse"][kind].status] for kind, (t, e) in P["errors"].items()]
    return [
        {"id": "rotation", "title": "First flexible frequency about a steady shoulder rotation (joints held)",
         "columns": ["model", "Ω = 0 (Hz)", "Ω = 4 rad/s (Hz)", "Ω = 6 rad/s (Hz)", "diverges from (rad/s)"],
         "rows": rows},
        {"id": "spin", "title": f"Spin-up from the straight arm, u1 = {SPIN_TORQUE:g} N m, u2 = 0",
         "columns": ["model", "status", "end (s)", "shoulder rate at the end (rad/s)", "largest link-1 tip deflection (mm)"],
         "rows": spin_rows},
        {"id": "pulse", "title": f"Pulse {PULSE} from θ2 = {PULSE_THETA2:g} rad: end-effector distance from "
                                 f"{P['reference']}",
         "columns": ["model", "at 0.6 s (mm)", "largest (mm)", "status"], "rows": pulse_rows},
    ]


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Steady rotation, spin-up and pulse on every model; figures, tables and data."""
    out_dir = Path(out_dir)
    progress(0, 4, "steady rotation")
    rot, held = rotation(arm), held_frequencies(arm)
    progress(1, 4, "spin-up and pulse")
    R = runs(arm, quick)
    P = pulse_errors(R)
    progress(2, 4, "spin-up beam")
    S = beam_runs(quick)
    progress(3, 4, "figures")
    figures = [*save_figure_pair(rotation_figure(rot, held), out_dir, "rotation"),
               *save_figure_pair(spin_figure(R), out_dir, "spin"),
               *save_figure_pair(pulse_figure(P), out_dir, "pulse"),
               *save_figure_pair(beam_figure(S), out_dir, "beam")]
    arrays = {f"spin_{k.replace('-', '_')}_{f}": getattr(tr, f) for k, tr in R["spin"].items() for f in ("t", "q", "qd", "tip")}
    arrays.update({f"rotation_{k.replace('-', '_')}_hz": r.frequencies_hz for k, r in rot.items()})
    arrays.update({f"beam_{k.replace('-', '_')}_{f}": getattr(S[k], f) for k in ("linear", "stiffened", "fem", "fem-fine")
                   if k in S for f in ("t", "tip_deflection")})
    data = [save_npz(out_dir / "fidelity.npz", omega=np.asarray(OMEGAS), **arrays)]
    progress(4, 4, "done")
    stiff, soft = rot["exact"], rot["exact-no-shortening"]
    spin = R["spin"]["exact"]
    checks = [("the model with shortening completes the spin-up", spin.status == "success", spin.status),
              ("its first flexible mode stays stable about every rate", bool(stiff.stable.all()),
               f"stable to {max(OMEGAS):g} rad/s" if stiff.stable.all() else f"diverges from {_divergence_rate(stiff):g} rad/s"),
              ("the model without shortening diverges about a steady rotation", not bool(soft.stable.all()),
               f"from {_divergence_rate(soft):g} rad/s"), *_beam_checks(S)]
    ok = all(c[1] for c in checks)
    div = _divergence_rate(soft)
    w0, w6 = stiff.frequencies_hz[0, 0], stiff.frequencies_hz[list(stiff.omega).index(6.0), 0]
    sp_soft = R["spin"]["exact-no-shortening"]
    summary = "\n\n".join(p for p in [
        "" if ok else "Failed check: " + "; ".join(f"{c}: {d}" for c, passed, d in checks if not passed) + ".",
        f"About a steady shoulder rotation with the joints held, the exact model without the links' axial shortening "
        f"loses its first flexible frequency and diverges from {div:.2f} rad/s; with the shortening the frequency "
        f"rises from {w0:.3f} Hz at rest to {w6:.3f} Hz at 6 rad/s (centrifugal stiffening). The explicit model has "
        "no centrifugal effect on its deflections at all.",
        f"Spun up by {SPIN_TORQUE:g} N m at the shoulder from the straight arm, the model without shortening ends "
        f"{sp_soft.status} at {float(sp_soft.t[-1]):.2f} s; the model with it ends {spin.status} at "
        f"{float(spin.t[-1]):.2f} s at {float(spin.qd[-1, 0]):.2f} rad/s.",
        R["fem_note"] and f"Finite-element comparison not run: {R['fem_note']}.",
        "" if "fem" not in R["spin"] else "The finite-element arm: spin-up " + ", pulse ".join(
            f"{R[k]['fem'].status} at {float(R[k]['fem'].t[-1]):.3g} s" for k in ("spin", "pulse"))
        + f"; the pulse errors are measured from {P['reference']}.",
        _beam_summary(S),
    ] if p)
    findings = [{"text": f"Without the axial shortening the first flexible mode of the spinning arm diverges from "
                         f"{div:.2f} rad/s; with it the mode stiffens to {w6:.3f} Hz at 6 rad/s",
                 "refs": ["rotation"], "headline": True},
                {"text": f"The spin-up ends {sp_soft.status} without the shortening and {spin.status} with it",
                 "refs": ["spin"]},
                {"text": f"The spin-up beam of Kane, Ryan & Banerjee ends {S['linear'].status} without the shortening; "
                         f"with it the tip lags at most {S['stiffened'].largest_deflection:.3f} m",
                 "refs": ["beam"]}]
    check_table = {"id": "checks", "title": "Checks of the model-fidelity study", "columns": ["check", "passed", "detail"],
                   "rows": [[c, "yes" if p else "NO", d] for c, p, d in checks]}
    captions = {"rotation": "First flexible frequency (left) and largest growth rate (right) about a steady shoulder "
                            "rotation, joints held; a missing frequency marks an unstable rotation.",
                "spin": f"Spin-up by {SPIN_TORQUE:g} N m at the shoulder: shoulder rate and link-1 tip deflection.",
                "pulse": f"Pulse {PULSE} from θ2 = {PULSE_THETA2:g} rad: end-effector distance of each model from "
                         f"{P['reference']}.",
                "beam": "Spin-up beam (Kane, Ryan & Banerjee): tip deflection in the rotating frame (left; the linear "
                        "model leaves the axes as it diverges) and the difference from the finite-element beam (right)."}
    return StudyResult(name=NAME, title=TITLE, summary=summary, figures=figures,
                       tables=[*_tables(rot, R, P), *_beam_tables(S, rot, held), check_table], metrics={
                           "divergence_rate_no_shortening_rad_s": div, "first_mode_rest_hz": float(w0),
                           "first_mode_6_rad_s_hz": float(w6), "spin_end_rate_rad_s": float(spin.qd[-1, 0]),
                           "spin_end_s": float(spin.t[-1]), "spin_no_shortening_end_s": float(sp_soft.t[-1]),
                           **_beam_metrics(S, held)},
                       success=ok, status="success" if ok else "check-failed",
                       message="all checks passed" if ok else "; ".join(c for c, p, _ in checks if not p),
                       data=data, captions=captions, findings=findings)


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
