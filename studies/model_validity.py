"""Model validity: where the explicit (design) model holds, against the exact model and more modes.

The explicit model of De Luca & Siciliano truncates the kinetic energy to first order in the
deflections; the exact model (``Arm(..., model="exact")``) keeps the same assumed-modes kinematics
untruncated. This study measures

* the **validity region** of the explicit model: along the first mode of each link, at elbow
  angles across [0, pi] rad, the smallest tip deflection (either sign) at which its inertia matrix
  B(q) stops being positive definite, and the smallest eigenvalue of the exact model's B at the
  same state;
* **large manoeuvres** simulated on the explicit model, the exact model with the same modes and the
  exact model with more modes: the tip distance of each from the reference (the exact model with
  the most modes) over time, the time the models part (tip distance above ``PART_TOL``) and the
  deflection reached by then; a run that leaves the model's validity ends ``model-invalid``.

Plain SI: m, rad, s, N m.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexcontrol.studies.framework import StudyResult, save_figure_pair, save_npz
from flexcontrol.viz.plotting import STYLES, figure_legend, pyplot, style_at

NAME = "model-validity"
TITLE = "Validity of the explicit model against the exact model"

#: Tip distance (m) at which two models are said to part.
PART_TOL = 1e-3
#: Bang-bang torque manoeuvres (profile, start elbow angle in rad): a large one from the issue
#: that breaks the explicit model, and a moderate one inside its validity region.
MANOEUVRES = (("large", "pulse:0.4,0,0.3", 1.5), ("moderate", "pulse:0.2,0.05,0.5", 0.0))
DURATION = 3.0
#: Integrator tolerance: model differences below 1 µm are not resolved at this tolerance.
RTOL = 1e-9


def _min_eig(arm, q) -> float:
    from flexcontrol.model.validity import smallest_eigenvalue

    return float(smallest_eigenvalue(arm, q))


def validity_region(explicit, exact, grid) -> dict:
    """Breakdown tip deflections (m, > 0 each way) of each link's first mode over ``grid``
    (:func:`flexcontrol.model.validity.definite_range`), and the exact model's smallest eigenvalue there."""
    from flexcontrol.model.validity import definite_range

    out = {"theta2": np.asarray(grid, dtype=float)}
    for link in (1, 2):
        ends = np.array([definite_range(explicit, float(th), link=link) for th in grid])
        out[f"link{link}_pos_m"], out[f"link{link}_neg_m"] = ends[:, 1], -ends[:, 0]
        out[f"link{link}_m"] = np.minimum(ends[:, 1], -ends[:, 0])
    eig = []
    for th, lo, hi in zip(grid, -out["link1_neg_m"], out["link1_pos_m"]):
        w = lo if abs(lo) <= abs(hi) else hi
        q = np.zeros(exact.nq)
        q[1] = th
        q[2] = (w if np.isfinite(w) else exact.lengths[0]) / float(exact.modes[0].phi_e[0])
        eig.append(_min_eig(exact, q))
    out["exact_min_eig_at_link1_breakdown"] = np.array(eig)
    return out


def manoeuvre_runs(arm, models, profile: str, theta2: float) -> dict:
    """Simulate ``profile`` from rest at (0, theta2) on each model spec; the tip distance to the last (reference)."""
    from flexcontrol import plant_from_spec, simulate

    runs = {}
    for spec in models:
        plant = plant_from_spec(arm, spec)
        tr = simulate(plant, plant.rest_state((0.0, theta2))[:plant.nq], duration=DURATION, torque=profile, rtol=RTOL)
        runs[spec] = {"trajectory": tr, "arm": plant}
    ref = runs[models[-1]]["trajectory"]
    for r in runs.values():
        tr = r["trajectory"]
        n = min(len(tr.t), len(ref.t))
        d = np.hypot(*(tr.tip[:n] - ref.tip[:n]).T)
        part = np.nonzero(d > PART_TOL)[0]
        w = np.abs(r["arm"].tip_deflections(tr.q))
        r.update(t=tr.t[:n], distance=d, part_time=float(tr.t[part[0]]) if part.size else None,
                 part_deflection=float(np.max(w[part[0]])) if part.size else None,
                 peak_deflection=float(np.max(w)) if len(w) else 0.0)
    return runs


def region_figure(reg, arm):
    """Breakdown deflections over the elbow angle; a link whose model never breaks down has no curve
    (and no legend entry: the caption says so)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.7, 2.9), layout="constrained")
    th = reg["theta2"]
    for link, k in ((1, 0), (2, 2)):
        for tag, ls in (("pos", "-"), ("neg", "--")):
            w = reg[f"link{link}_{tag}_m"]
            ax.plot(th, np.where(np.isfinite(w), 1e3 * w, np.nan), **(style_at(k + (tag == "neg"), markers=False)
                                                                    | {"linestyle": ls}),
                    marker=STYLES[k + (tag == "neg")][2], ms=3.5, mfc="none",
                    label=f"link {link}, {'positive' if tag == 'pos' else 'negative'} first-mode deflection")
    ax.set(xlabel=r"elbow angle $\theta_2$ (rad)", ylabel="tip deflection at breakdown (mm)")
    figure_legend(fig, ncol=2)
    return fig


def distance_figure(cases):
    plt = pyplot()
    fig, axes = plt.subplots(1, len(cases), figsize=(6.7, 2.9), layout="constrained", sharey=True)
    for ax, (label, runs) in zip(np.atleast_1d(axes), cases.items()):
        specs = list(runs)
        for k, spec in enumerate(specs[:-1]):
            r = runs[spec]
            st = style_at(k, n=len(r["t"]))
            ax.semilogy(r["t"], np.maximum(1e3 * r["distance"], 1e-6), **(st | {"linewidth": 0.8}), label=spec)
            if r["trajectory"].status != "success":
                ax.plot(r["t"][-1:], [max(1e3 * r["distance"][-1], 1e-6)], "x", color=st["color"], ms=7, mew=1.5,
                        label="run ended early")
        ax.axhline(1e3 * PART_TOL, color="0.4", ls=":", lw=0.8)
        ax.set(xlabel="time (s)", title=f"{label} manoeuvre, against {specs[-1]}")
    np.atleast_1d(axes)[0].set_ylabel("tip distance (mm)")
    figure_legend(fig)
    return fig


def _tables(reg, cases, show) -> tuple[dict, dict]:
    th = reg["theta2"]
    rows = [[f"{th[i]:.3g}", *[f"{1e3 * reg[k][i]:.4g}" if np.isfinite(reg[k][i]) else "none"
                               for k in ("link1_pos_m", "link1_neg_m", "link2_pos_m", "link2_neg_m")],
             f"{reg['exact_min_eig_at_link1_breakdown'][i]:.3g}"] for i in show]
    region = {"id": "region", "title": "Tip deflection at which the explicit model's inertia matrix loses positive "
              "definiteness, along the first mode of each link",
              "columns": ["theta2 (rad)", "link 1, + (mm)", "link 1, - (mm)", "link 2, + (mm)", "link 2, - (mm)",
                          "exact min eig of B (kg m²)"], "rows": rows,
              "note": "The last column is the smallest eigenvalue of the exact model's B at the link-1 breakdown state."}
    mrows = []
    for label, runs in cases.items():
        for spec, r in runs.items():
            tr = r["trajectory"]
            mrows.append([label, spec, tr.status, f"{tr.t[-1]:.3g}", f"{1e3 * float(np.max(r['distance'])):.3g}",
                          "-" if r["part_time"] is None else f"{r['part_time']:.3g}",
                          "-" if r["part_deflection"] is None else f"{1e3 * r['part_deflection']:.3g}",
                          f"{1e3 * r['peak_deflection']:.3g}"])
    runs_t = {"id": "manoeuvres", "title": f"Bang-bang manoeuvres on each model ({DURATION:g} s, rtol {RTOL:g}); "
              "distances to the reference (last model of each manoeuvre)",
              "columns": ["manoeuvre", "model", "status", "end (s)", "max tip distance (mm)",
                          f"parts at (s, > {1e3 * PART_TOL:g} mm)", "deflection there (mm)", "peak deflection (mm)"],
              "rows": mrows}
    return region, runs_t


def _findings(reg, cases) -> tuple[dict, list]:
    w1 = reg["link1_m"]
    fin = np.isfinite(w1)
    m = {"validity_link1_min_mm": float(1e3 * np.min(w1[fin])) if fin.any() else float("inf"),
         "validity_link2_min_mm": float(1e3 * np.min(reg["link2_m"][np.isfinite(reg["link2_m"])]))
         if np.isfinite(reg["link2_m"]).any() else float("inf"),
         "exact_min_eig_at_breakdown": float(np.min(reg["exact_min_eig_at_link1_breakdown"]))}
    i = int(np.argmin(np.where(fin, w1, np.inf)))
    link2 = (f"at {m['validity_link2_min_mm']:.3g} mm for link 2" if np.isfinite(m["validity_link2_min_mm"])
             else "not at all along link 2's first mode up to one link length")
    findings = [{"text": f"The explicit model's inertia matrix loses positive definiteness at link-1 tip deflections "
                         f"down to {m['validity_link1_min_mm']:.3g} mm (at theta2 = {reg['theta2'][i]:.3g} rad), and "
                         f"{link2}; the exact model's stays positive definite there (smallest eigenvalue "
                         f"{m['exact_min_eig_at_breakdown']:.2g} kg m²)",
                 "refs": ["region", "validity_region"], "headline": True}]
    big = cases.get("large", {})
    if big:
        specs = list(big)
        ex, ref = big[specs[0]]["trajectory"], specs[-1]
        m["large_explicit_status"] = ex.status
        m["large_explicit_end_s"] = float(ex.t[-1])
        findings.append({"text": f"On the large manoeuvre the explicit model ends {ex.status} at t = {ex.t[-1]:.3g} s "
                                 f"while the exact models run the full {DURATION:g} s; it parts from {ref} by more than "
                                 f"{1e3 * PART_TOL:g} mm at t = {big[specs[0]]['part_time'] or float('nan'):.3g} s",
                         "refs": ["manoeuvres", "tip_distance"]})
    mod = cases.get("moderate", {})
    if mod:
        specs = list(mod)
        d = {s: 1e3 * float(np.max(mod[s]["distance"])) for s in specs[:-1]}
        m.update({f"moderate_max_distance_{s.replace(':', '_')}_mm": v for s, v in d.items()})
        findings.append({"text": "On the moderate manoeuvre the largest tip distance to " + specs[-1] + " is "
                                 + ", ".join(f"{v:.3g} mm ({s})" for s, v in d.items()),
                         "refs": ["manoeuvres", "tip_distance"]})
    return m, findings


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Validity region and manoeuvres (see the module docstring); files go to ``out_dir``."""
    from flexcontrol import Arm

    out_dir = Path(out_dir)
    grid = np.linspace(0.0, np.pi, 7 if quick else 19)
    n = arm.parameters.n_modes[0]
    models = ("explicit", f"exact:{n}", f"exact:{n + 1}") if quick else ("explicit", f"exact:{n}", f"exact:{n + 1}",
                                                                           f"exact:{n + 2}")
    progress(0, 3, "validity region")
    reg = validity_region(arm, Arm(arm.parameters, model="exact"), grid)
    progress(1, 3, "manoeuvres")
    cases = {label: manoeuvre_runs(arm, models, prof, th2) for label, prof, th2 in MANOEUVRES}
    progress(2, 3, "figures")
    figures = [*save_figure_pair(region_figure(reg, arm), out_dir, "validity_region"),
               *save_figure_pair(distance_figure(cases), out_dir, "tip_distance")]
    show = range(0, len(grid), 1 if quick else 3)
    region_t, runs_t = _tables(reg, cases, show)
    metrics, findings = _findings(reg, cases)
    data = [save_npz(out_dir / "validity.npz", **{k: np.asarray(v) for k, v in reg.items()})]
    progress(3, 3, "done")
    ex_large = cases["large"][models[0]]["trajectory"]
    summary = (f"The explicit model was probed at {len(grid)} elbow angles and simulated against the exact model "
               f"with {', '.join(models[1:])} modes per link on two bang-bang manoeuvres "
               f"({'; '.join(f'{lbl}: {p} from theta2 = {t:g} rad' for lbl, p, t in MANOEUVRES)}). "
               f"On the large one the explicit model ends with status {ex_large.status} at {ex_large.t[-1]:.3g} s. "
               "Closed-loop evaluations in the other studies therefore use the exact model as the plant.")
    flat = [k for k in (1, 2) if not np.isfinite(reg[f"link{k}_m"]).any()]
    captions = {"validity_region": "Link tip deflection, along each link's first mode, at which the explicit model's "
                                   "B(q) stops being positive definite, over the elbow angle (B is positive definite "
                                   "below the curves)"
                                   + ("." if not flat else f"; no curve for link {' or '.join(map(str, flat))}: the model "
                                      "stays positive definite up to one link length along it at every angle."),
                "tip_distance": f"Tip distance of each model to the reference (log scale; dotted: {1e3 * PART_TOL:g} mm; "
                                "x: the run ended early)."}
    return StudyResult(name=NAME, title=TITLE, summary=summary, figures=figures, tables=[region_t, runs_t],
                       metrics=metrics, success=True, status="success", message="measured", data=data,
                       captions=captions, findings=findings)


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
