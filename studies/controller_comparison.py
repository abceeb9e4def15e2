"""Controller comparison: every controller, designed on the explicit model, evaluated on the exact plant.

Each controller of the toolbox is designed on the explicit two-mode model of the arm with its
default, rule-based design (see :mod:`flexcontrol.design` and :mod:`flexcontrol.mpc`) and run on
the exact model with three modes per link (``PLANT_SPEC``): a plant that is not the design model.
Two rest-to-rest joint manoeuvres:

* **small**: a step of ``SMALL_STEP`` rad on both joints, in the linear regime, where the torque
  limit is not reached;
* **large**: from the straight arm to (0.5, 0.5) rad, which saturates the actuators.

Equal terms: one plant, one start, one torque limit ``torque_limit(arm)`` (the arm's declared
limit, else ``DEFAULT_TORQUE_LIMIT``) saturating every controller and constraining the MPCs; on
the large manoeuvre every controller reaches it, so they compare at equal peak torque.

Metrics per run (:func:`flexcontrol.design.manoeuvre_metrics`): tip settling time (tip within
1 mm of its target and staying), tip overshoot, steady offset, residual vibration (RMS about the
final mean), peak and RMS torque, peak deflection, energy. Verdict
(:func:`flexcontrol.design.metrics.verdict`): a run passes only if it succeeds on the plant, the
tip settles, tip overshoot is within the manoeuvre's bound and, for linear designs, the loop
margins meet the robustness rule. Outcomes: settled / not settled / unstable / model-invalid.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flexcontrol.studies.framework import StudyResult, save_figure_pair, save_npz, save_table_csv
from flexcontrol.studies.setup import PLANT_SPEC, plant_for, run_closed_loop, slug
from flexcontrol.viz.plotting import color_for, pyplot

NAME = "controller-comparison"
TITLE = "Controller comparison on the exact plant"

#: Torque limit (N m) when the arm declares none: of the order of the benchmark's actuators.
DEFAULT_TORQUE_LIMIT = (2.0, 1.0)
#: Joint step of the small manoeuvre, rad.
SMALL_STEP = 0.05
#: (label, start, target) of the manoeuvres, rad; durations (quick, full), s.
MANOEUVRES = (("small", (0.0, 0.5), (SMALL_STEP, 0.5 + SMALL_STEP)), ("large", (0.0, 0.0), (0.5, 0.5)))
DURATION = (4.0, 8.0)
#: (registry name, label, build options) of the compared controllers, in table order.
CONTROLLERS = (
    ("pd", "joint PD", {}),
    ("place", "pole placement", {}),
    ("lqr", "LQR", {}),
    ("dlqr", "DLQR", {}),
    ("lqg", "LQG", {}),
    ("shaped", "input shaping (ZVD) + LQR", {}),
    ("composite", "two-time-scale", {}),
    ("redefined-output", "reflected tip", {}),
    ("lmpc", "linear MPC", {}),
    ("lmpc", "linear MPC, no deflection bound", {"modal_deflection": None}),
    ("nmpc-rti", "NMPC-RTI", {}),
)


def torque_limit(arm) -> tuple[float, float]:
    """The limit of the comparison: the arm's declared torque limit, else :data:`DEFAULT_TORQUE_LIMIT` (N m)."""
    lim = arm.parameters.limits.torque
    return tuple(float(v) for v in lim) if lim is not None else DEFAULT_TORQUE_LIMIT


def manoeuvres(quick: bool):
    from flexcontrol import Manoeuvre

    d = DURATION[0 if quick else 1]
    return {label: Manoeuvre(start=s, target=g, duration=d, window=1.0) for label, s, g in MANOEUVRES}


def run_all(arm, plant, mans: dict, limit, progress, controllers=CONTROLLERS) -> dict:
    """``{manoeuvre: [record, ...]}`` for every controller (records of :func:`run_closed_loop`)."""
    out, k, n = {}, 0, len(mans) * len(controllers)
    for label, man in mans.items():
        out[label] = []
        for name, clabel, opts in controllers:
            progress(k, n + 1, f"{label}: {clabel}")
            out[label].append(run_closed_loop(arm, plant, name, man, torque_limit=limit, label=clabel, **opts))
            k += 1
    return out


def _mm(v):
    return "-" if v is None or not math.isfinite(v) else f"{1e3 * v:.3g}"


def _s(v):
    return "never" if not math.isfinite(v) else f"{v:.3g}"


def metrics_table(label: str, man, runs) -> dict:
    rows = []
    for r in runs:
        m, mg = r["metrics"], r["margins"]
        gm = "-" if mg is None or not mg.success else f"{min(c.gain_margin_upper for c in mg.channels.values()):.3g}"
        pm = "-" if mg is None or not mg.success else f"{min(c.phase_margin_deg for c in mg.channels.values()):.3g}"
        st = r["solver"]
        step = "-" if not st else f"{1e3 * st.get('p99_step_s', math.nan):.3g}"
        rows.append([r["label"], r["outcome"], _s(m["tip_settling_time_s"]), f"{m['tip_overshoot_pct']:.3g}",
                     _mm(m["residual_vibration_m"]), _mm(m["steady_offset_m"]),
                     f"{max(m['peak_torque1_nm'], m['peak_torque2_nm']):.3g}", _mm(m["peak_deflection_m"]),
                     f"{m['energy_j']:.3g}", gm, pm, step, "pass" if r["passed"] else r["reason"]])
    return {"id": f"metrics-{label}",
            "title": f"{label.capitalize()} manoeuvre, theta {man.start} -> {man.target} rad, {man.duration:g} s, "
                     f"on the {PLANT_SPEC} plant",
            "columns": ["controller", "outcome", "tip settling (s)", "tip overshoot (%)", "residual vibration (mm)",
                        "steady offset (mm)", "peak torque (N m)", "peak deflection (mm)", "energy (J)",
                        "min upper GM", "min PM (deg)", "MPC step p99 (ms)", "verdict"],
            "rows": rows,
            "note": "GM: gain margin factor, PM: phase margin, per torque channel of the sampled loop (linear designs); "
                    "MPC step time measured in this run."}


def _tip_error_figure(arm, runs_by_man):
    plt = pyplot()
    fig, axes = plt.subplots(1, len(runs_by_man), figsize=(6.7, 3.2), layout="constrained", sharey=True)
    for ax, (label, runs) in zip(np.atleast_1d(axes), runs_by_man.items()):
        for r in runs:
            tr = r["trajectory"]
            goal = arm.tip_position(np.r_[r["man"].target, np.zeros(arm.nq - 2)])
            e = np.hypot(*(tr.tip - goal).T)
            ax.semilogy(tr.t, np.maximum(1e3 * e, 1e-4), color=color_for(r["label"]), lw=0.9, label=r["label"])
            if r["outcome"] not in ("settled", "not settled"):
                ax.plot(tr.t[-1:], [max(1e3 * e[-1], 1e-4)], "x", color=color_for(r["label"]), ms=8, mew=2)
        ax.axhline(1.0, color="0.3", ls="--", lw=0.8)
        ax.set(xlabel="time (s)", title=f"{label} manoeuvre")
    np.atleast_1d(axes)[0].set_ylabel("tip distance to target (mm)")
    np.atleast_1d(axes)[-1].legend(fontsize=6.5, loc="upper right")
    return fig


def _torque_figure(runs, limit):
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(6.7, 3.8), layout="constrained", sharex=True)
    for r in runs:
        tr = r["trajectory"]
        for i in range(2):
            ax[i].step(tr.t, tr.u[:, i], where="post", color=color_for(r["label"]), lw=0.8, label=r["label"])
    for i in range(2):
        for s in (-1, 1):
            ax[i].axhline(s * limit[i], color="0.3", ls="--", lw=0.8)
        ax[i].set(ylabel=f"tau{i + 1} (N m)")
    ax[1].set_xlabel("time (s)")
    ax[0].legend(fontsize=6.5, ncol=4, loc="upper right")
    return fig


def _findings(tables_by_man: dict, runs_by_man: dict) -> list:
    out = []
    for label, runs in runs_by_man.items():
        tid = f"metrics-{label}"
        passed = [r for r in runs if r["passed"]]
        if passed:
            best = min(passed, key=lambda r: r["metrics"]["tip_settling_time_s"])
            out.append({"text": f"On the {label} manoeuvre {len(passed)} of {len(runs)} controllers pass; the fastest to "
                                f"settle the tip within 1 mm is {best['label']} "
                                f"({best['metrics']['tip_settling_time_s']:.3g} s, residual vibration "
                                f"{_mm(best['metrics']['residual_vibration_m'])} mm)",
                        "refs": [tid, "tip_error"], "headline": label == "large"})
        else:
            out.append({"text": f"No controller passes the {label} manoeuvre", "refs": [tid]})
        for r in runs:
            if not r["passed"]:
                out.append({"text": f"{r['label']} fails the {label} manoeuvre: {r['reason']} (outcome {r['outcome']})",
                            "refs": [tid]})
        invalid = [r["label"] for r in runs if r["outcome"] == "model-invalid"]
        if invalid:
            out.append({"text": f"On the {label} manoeuvre {', '.join(invalid)} drive the plant out of the model's "
                                "validity region; these runs are counted as model-invalid, not as instability",
                        "refs": [tid]})
    return out


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Every controller on both manoeuvres (see the module docstring); files go to ``out_dir``."""
    out_dir = Path(out_dir)
    plant, limit, mans = plant_for(arm), torque_limit(arm), manoeuvres(quick)
    runs_by_man = run_all(arm, plant, mans, limit, progress)
    for label, runs in runs_by_man.items():
        for r in runs:
            r["man"] = mans[label]
    tables = [metrics_table(label, mans[label], runs) for label, runs in runs_by_man.items()]
    figures = [*save_figure_pair(_tip_error_figure(plant, runs_by_man), out_dir, "tip_error"),
               *save_figure_pair(_torque_figure(runs_by_man["large"], limit), out_dir, "torques")]
    data = [save_table_csv(t, out_dir / f"{t['id']}.csv") for t in tables]
    arrays = {}
    for label, runs in runs_by_man.items():
        for r in runs:
            tr, s = r["trajectory"], f"{label}_{slug(r['label'])}"
            arrays.update({f"{s}_t": tr.t, f"{s}_q": tr.q, f"{s}_u": tr.u, f"{s}_tip": tr.tip})
    data.append(save_npz(out_dir / "trajectories.npz", **arrays))
    metrics = {f"{label}_{slug(r['label'])}_{k}": r["metrics"][k] for label, runs in runs_by_man.items() for r in runs
               for k in ("tip_settling_time_s", "residual_vibration_m", "tip_overshoot_pct", "peak_deflection_m")}
    metrics.update({f"{label}_passed": sum(r["passed"] for r in runs) for label, runs in runs_by_man.items()})
    progress(1, 1, "done")
    summary = (f"{len(CONTROLLERS)} controllers, each designed on the explicit {'+'.join(str(m.n) for m in arm.modes)}-mode "
               f"model with its default design, run on the {PLANT_SPEC} plant (the exact model with three modes per "
               f"link) on a small ({SMALL_STEP:g} rad) and a large joint manoeuvre, all with the torque limit "
               f"{limit} N m. Linear designs run at their 1 kHz design rate, the MPCs at their own rate with the torque "
               "held in between.")
    captions = {"tip_error": "Tip distance to the target (log scale; dashed: the 1 mm band; x: the run ended early).",
                "torques": f"Joint torques on the large manoeuvre (dashed: the limits {limit} N m)."}
    return StudyResult(name=NAME, title=TITLE, summary=summary, figures=figures, tables=tables, metrics=metrics,
                       success=True, status="success", message="compared", data=data, captions=captions,
                       findings=_findings({t["id"]: t for t in tables}, runs_by_man))


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
