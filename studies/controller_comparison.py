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


def _short(reason: str) -> str:
    """The verdict's reason in a few words for the table (the full reason is in the findings)."""
    for key, short in (("pass", "pass"), ("not settled", "tip not settled"), ("overshoot", "overshoot"),
                       ("model invalid", "model invalid"), ("gain margin", "gain margin"), ("phase margin", "phase margin"),
                       ("did not succeed", "run failed"), ("design failed", "design failed")):
        if key in reason:
            return short
    return reason.split(":")[0][:24]


def metrics_table(label: str, man, runs) -> dict:
    rows = []
    for r in runs:
        m = r["metrics"]
        rows.append([r["label"], r["outcome"], _s(m["tip_settling_time_s"]), f"{m['tip_overshoot_pct']:.3g}",
                     _mm(m["residual_vibration_m"]), _mm(m["steady_offset_m"]),
                     f"{max(m['peak_torque1_nm'], m['peak_torque2_nm']):.3g}", _mm(m["peak_deflection_m"]),
                     f"{m['energy_j']:.3g}", "pass" if r["passed"] else _short(r["reason"])])
    return {"id": f"metrics-{label}",
            "title": f"{label.capitalize()} manoeuvre, theta {man.start} -> {man.target} rad, {man.duration:g} s, "
                     f"on the {PLANT_SPEC} plant",
            "columns": ["controller", "outcome", "tip settling (s)", "tip overshoot (%)", "residual vibration (mm)",
                        "offset (mm)", "peak torque (N m)", "peak deflection (mm)", "energy (J)", "verdict"],
            "rows": rows,
            "note": "Tip settling: tip within 1 mm of its target and staying; residual vibration: RMS about the final "
                    "mean over the last second; offset: distance of that mean from the target."}


def loop_table(runs_by_man) -> dict:
    """Margins of the linear designs and step times of the MPCs (large manoeuvre)."""
    rows = []
    for r in runs_by_man["large"]:
        mg, st = r["margins"], r["solver"]
        ok = mg is not None and mg.success
        rows.append([r["label"], "-" if math.isnan(r["rate_hz"]) else f"{r['rate_hz']:g}",
                     f"{min(c.gain_margin_upper for c in mg.channels.values()):.3g}" if ok else "-",
                     f"{min(c.phase_margin_deg for c in mg.channels.values()):.3g}" if ok else "-",
                     ("yes" if mg.one_sample_delay_stable else "no") if ok else "-",
                     f"{1e3 * st.get('median_step_s', math.nan):.3g}" if st else "-",
                     f"{1e3 * st.get('p99_step_s', math.nan):.3g}" if st else "-",
                     str(st.get("fallbacks", "-")) if st else "-"])
    return {"id": "loops", "title": "Loop robustness of the linear designs and computation of the MPCs (large manoeuvre)",
            "columns": ["controller", "rate (Hz)", "min upper gain margin", "min phase margin (deg)",
                        "stable with 1 sample delay", "MPC step median (ms)", "MPC step p99 (ms)", "MPC fallbacks"],
            "rows": rows, "note": "Margins per torque channel of the sampled design loop; gain margins are factors on "
                                  "that torque. MPC step times measured in this run on this machine."}


def _tip_error_figure(arm, runs_by_man):
    plt = pyplot()
    fig, axes = plt.subplots(1, len(runs_by_man), figsize=(6.7, 4.0), layout="constrained", sharey=True)
    for ax, (label, runs) in zip(np.atleast_1d(axes), runs_by_man.items()):
        for r in runs:
            tr = r["trajectory"]
            if tr is None:
                continue
            goal = arm.tip_position(np.r_[r["man"].target, np.zeros(arm.nq - 2)])
            e = np.hypot(*(tr.tip - goal).T)
            ax.semilogy(tr.t, np.maximum(1e3 * e, 1e-4), color=color_for(r["label"]), lw=0.9, label=r["label"])
            if r["outcome"] not in ("settled", "not settled"):
                ax.plot(tr.t[-1:], [max(1e3 * e[-1], 1e-4)], "x", color=color_for(r["label"]), ms=8, mew=2)
        ax.axhline(1.0, color="0.3", ls="--", lw=0.8)
        ax.set(xlabel="time (s)", title=f"{label} manoeuvre")
    np.atleast_1d(axes)[0].set_ylabel("tip distance to target (mm)")
    handles, labels = np.atleast_1d(axes)[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=6.5)
    return fig


def _torque_figure(runs, limit):
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(6.7, 4.6), layout="constrained", sharex=True)
    for r in runs:
        tr = r["trajectory"]
        if tr is None:
            continue
        for i in range(2):
            ax[i].step(tr.t, tr.u[:, i], where="post", color=color_for(r["label"]), lw=0.8, label=r["label"])
    for i in range(2):
        for s in (-1, 1):
            ax[i].axhline(s * limit[i], color="0.3", ls="--", lw=0.8)
        ax[i].set(ylabel=f"tau{i + 1} (N m)")
    ax[1].set_xlabel("time (s)")
    handles, labels = ax[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=6.5)
    return fig


def _findings(tables_by_man: dict, runs_by_man: dict) -> list:
    out = []
    for label, runs in runs_by_man.items():
        tid = f"metrics-{label}"
        passed = sorted((r for r in runs if r["passed"]), key=lambda r: r["metrics"]["tip_settling_time_s"])
        if passed:
            calm = min(passed, key=lambda r: r["metrics"]["residual_vibration_m"])
            ranking = ", ".join(f"{r['label']} ({r['metrics']['tip_settling_time_s']:.3g} s)" for r in passed)
            out.append({"text": f"For the {label} manoeuvre use {passed[0]['label']}: {len(passed)} of {len(runs)} "
                                f"controllers pass, fastest first: {ranking}; the least residual vibration among them is "
                                f"{calm['label']}'s ({_mm(calm['metrics']['residual_vibration_m'])} mm)",
                        "refs": [tid, "tip_error"], "headline": True})
        else:
            out.append({"text": f"No controller passes the {label} manoeuvre", "refs": [tid], "headline": True})
        groups: dict = {}
        for r in runs:
            if not r["passed"]:
                groups.setdefault(_short(r["reason"]), []).append(r["label"])
        for reason, labels in groups.items():
            out.append({"text": f"On the {label} manoeuvre {', '.join(labels)} fail: {reason}", "refs": [tid]})
    linear = [r for r in runs_by_man["large"] if r["margins"] is not None and r["margins"].success]
    if linear:
        gm = min(min(c.gain_margin_upper for c in r["margins"].channels.values()) for r in linear)
        pm = min(min(c.phase_margin_deg for c in r["margins"].channels.values()) for r in linear)
        out.append({"text": f"Every linear design keeps an upper gain margin of at least {gm:.3g} and a phase margin of at "
                            f"least {pm:.3g} deg on each torque channel of its sampled loop", "refs": ["loops"]})
    mpc = [r for r in runs_by_man["large"] if r["solver"]]
    if mpc:
        out.append({"text": "MPC steps take " + ", ".join(
            f"{1e3 * r['solver'].get('p99_step_s', math.nan):.3g} ms ({r['label']})" for r in mpc)
            + " at the 99th percentile on this machine", "refs": ["loops"]})
    return out


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Every controller on both manoeuvres (see the module docstring); files go to ``out_dir``."""
    out_dir = Path(out_dir)
    plant, limit, mans = plant_for(arm), torque_limit(arm), manoeuvres(quick)
    runs_by_man = run_all(arm, plant, mans, limit, progress)
    for label, runs in runs_by_man.items():
        for r in runs:
            r["man"] = mans[label]
    tables = [metrics_table(label, mans[label], runs) for label, runs in runs_by_man.items()] + [loop_table(runs_by_man)]
    figures = [*save_figure_pair(_tip_error_figure(plant, runs_by_man), out_dir, "tip_error"),
               *save_figure_pair(_torque_figure(runs_by_man["large"], limit), out_dir, "torques")]
    data = [save_table_csv(t, out_dir / f"{t['id']}.csv") for t in tables]
    arrays = {}
    for label, runs in runs_by_man.items():
        for r in (r for r in runs if r["trajectory"] is not None):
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
