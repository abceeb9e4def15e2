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
tip settles, tip overshoot is within the manoeuvre's bound and the loop margins meet the
robustness rule: a linear design's own loop, an MPC's law with no constraint active
(:func:`flexcontrol.mpc.analysis.unconstrained_design`). Outcomes: settled / not settled / unstable / model-invalid.

Real time: each controller's median and 99th-percentile step time against its sample period (the
MPCs' solver statistics of the run; the linear designs' controller call, timed on the run's states).
Choosing (:func:`choose`): only passing controllers whose p99 step time fits their period are
recommended; settling times within one sample period of the slower controller of a pair (plus the
simulator's step, on whose grid both are read) are a tie,
broken only by a residual vibration that differs by more than ``REL_TOL`` (and ``VIBRATION_FLOOR``);
otherwise the finding says "tie" with the numbers and recommends none. Variants whose table rows are
identical in every column (:func:`identical_groups`) are merged into one row and one curve named
after all of them, with the reason they coincide.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flexcontrol.studies.framework import StudyResult, save_figure_pair, save_npz, save_table_csv
from flexcontrol.studies.setup import PLANT_SPEC, ROBUST_SAMPLES, plant_for, run_closed_loop, slug
from flexcontrol.viz.plotting import color_for, figure_legend, pyplot, style_for

NAME = "controller-comparison"
TITLE = "Controller comparison on the exact plant"
#: Relative cost, for the order in which `study all` starts the single studies (flexcontrol.studies.batch).
COST = 5.0
TIMED = True  # real-time verdicts: runs with the machine to itself (flexcontrol.studies.batch)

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
#: Relative difference of a metric other than settling time below which two controllers tie: one deterministic
#: run on the nominal plant does not rank them (the plants of the robustness study, EI ±10 %, payload ±0.1 kg,
#: spread these metrics by more).
REL_TOL = 0.10
#: Residual vibrations (m) closer than this tie: model differences below 1 µm are not resolved at the
#: simulator's integrator tolerance (see the model-validity study).
VIBRATION_FLOOR = 1e-6
#: Controller calls timed per linear design (its step time; MPCs report their own).
TIMED_CALLS = 1000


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


def _s(v, decimals: int | None = None):
    if not math.isfinite(v):
        return "never"
    return f"{v:.3g}" if decimals is None else f"{v:.{decimals}f}"


def _ms(v):
    return "-" if v is None or not math.isfinite(v) else f"{1e3 * v:.3g}"


def _short(reason: str) -> str:
    """The verdict's reason in a few words for the table (the full reason is in the findings)."""
    for key, short in (("pass", "pass"), ("not settled", "tip not settled"), ("overshoot", "overshoot"),
                       ("model invalid", "model invalid"), ("gain margin", "gain margin"), ("phase margin", "phase margin"),
                       ("did not succeed", "run failed"), ("design failed", "design failed")):
        if key in reason:
            return short
    return reason.split(":")[0][:24]


def _row(r) -> list:
    m = r["metrics"]
    return [r["label"], r["outcome"], _s(m["tip_settling_time_s"], 3), f"{m['tip_overshoot_pct']:.3g}",
            _mm(m["residual_vibration_m"]), _mm(m["steady_offset_m"]),
            f"{max(m['peak_torque1_nm'], m['peak_torque2_nm']):.3g}", _mm(m["peak_deflection_m"]),
            f"{m['energy_j']:.3g}", "pass" if r["passed"] else _short(r["reason"])]


def identical_groups(runs_by_man: dict) -> list[list[int]]:
    """Indices of the controllers whose metrics rows are identical in every column on every manoeuvre.

    Only controllers that ran are merged (two failed designs share empty rows, not a behaviour).

    Examples
    --------
    >>> m = dict(tip_settling_time_s=1.0, tip_overshoot_pct=0.0, residual_vibration_m=1e-4, steady_offset_m=0.0,
    ...          peak_torque1_nm=1.0, peak_torque2_nm=0.5, peak_deflection_m=0.01, energy_j=0.1)
    >>> rec = lambda lb, e: {"label": lb, "outcome": "settled", "passed": True, "reason": "pass",
    ...                      "trajectory": object(), "metrics": m | {"energy_j": e}}
    >>> identical_groups({"small": [rec("a", 0.1), rec("b", 0.2), rec("c", 0.1)]})
    [[0, 2], [1]]
    """
    groups: dict = {}
    n = len(next(iter(runs_by_man.values())))
    for i in range(n):
        ran = all(runs[i]["trajectory"] is not None for runs in runs_by_man.values())
        key = tuple(tuple(_row(runs[i])[1:]) for runs in runs_by_man.values()) if ran else ("alone", i)
        groups.setdefault(key, []).append(i)
    return sorted(groups.values(), key=lambda g: g[0])


def merged(runs: list, groups: list[list[int]]) -> list:
    """One record per group, named after all its members (``"a = b"``); ``members`` lists their labels."""
    return [dict(runs[g[0]], label=" = ".join(runs[i]["label"] for i in g), members=[runs[i]["label"] for i in g])
            for g in groups]


def metrics_table(label: str, man, runs) -> dict:
    merged_note = (" Rows naming several controllers (a = b): their runs give the same numbers in every column."
                   if any(len(r.get("members", [r["label"]])) > 1 for r in runs) else "")
    return {"id": f"metrics-{label}",
            "title": f"{label.capitalize()} manoeuvre, theta {man.start} -> {man.target} rad, {man.duration:g} s, "
                     f"on the {PLANT_SPEC} plant",
            "columns": ["controller", "outcome", "tip settling (s)", "tip overshoot (%)", "residual vibration (mm)",
                        "offset (mm)", "peak torque (N m)", "peak deflection (mm)", "energy (J)", "verdict"],
            "rows": [_row(r) for r in runs],
            "note": "Tip settling: tip within 1 mm of its target and staying; residual vibration: RMS about the final "
                    "mean over the last second; offset: distance of that mean from the target." + merged_note}


def _damping(z) -> str:
    if z is None:
        return "-"
    return "none" if z == 0 else (f"> {100 * 0.1:g}" if not math.isfinite(z) else f"{100 * z:g}")


def loop_table(runs_by_man) -> dict:
    """Margins of the linear designs and of the MPCs' unconstrained laws (large manoeuvre): on the
    design model, on the check plant and over the plant set."""
    from flexcontrol.design.onplant import PlantSpread

    rows = []
    for r in runs_by_man["large"]:
        mg = r["margins"]
        if mg is None:
            continue
        ok = mg.success
        op, pm, rb = r.get("on_plant"), r.get("plant_margins"), r.get("robust")
        rows.append([r["label"], f"{r['rate_hz']:g}",
                     f"{min(c.gain_margin_upper for c in mg.channels.values()):.3g}" if ok else "-",
                     f"{min(c.phase_margin_deg for c in mg.channels.values()):.3g}" if ok else "-",
                     ("yes" if mg.one_sample_delay_stable else "no") if ok else "-",
                     "-" if op is None else f"{max(op.radius.values()):.6f}" + ("" if op.stable else f" at {op.worst_hz:.0f} Hz"),
                     f"{min(c.gain_margin_upper for c in pm.channels.values()):.3g}" if pm is not None and pm.success else "-",
                     _damping(r.get("damping_needed")),
                     "-" if rb is None else f"{100 * rb.fraction_stable:.0f}"])
    sp = PlantSpread()
    modes = next((r["on_plant"].plant_modes for r in runs_by_man["large"] if r.get("on_plant") is not None), "-")
    return {"id": "loops", "title": "Loop robustness (large manoeuvre): design model, check plant, plant set",
            "columns": ["controller", "rate (Hz)", "min upper gain margin (-)", "min phase margin (deg)",
                        "stable with one sample of delay", "check plant: max |z| (torques x1, x1.5)",
                        "check plant: min upper gain margin (-)", "check plant: damping needed (%)",
                        "plant set: stable (%)"],
            "rows": rows, "note": "Margins per torque channel of the sampled design loop (for the MPCs: their law with no "
                                  "constraint active, the first torque of the unconstrained QP), the smaller of the two "
                                  "channels; gain margins are factors on that torque. Check plant: the arm with "
                                  f"{modes} modes per link and no damping, the design's sensors (ideal-state designs "
                                  "see it through the design model's coordinates, LQG through its encoders and root "
                                  "gauges), the largest |z| with either torque scaled by 1 or 1.5 (stable below 1), "
                                  "and the smallest modal damping ratio on every mode with which it is stable. "
                                  f"Plant set: {ROBUST_SAMPLES} plants with payload x{sp.payload[0]:g}-{sp.payload[1]:g}, "
                                  f"EI per link x{sp.stiffness[0]:g}-{sp.stiffness[1]:g}, {sp.modes[0]}-{sp.modes[1]} "
                                  f"modes, damping {sp.damping[0]:g}-{100 * sp.damping[1]:g} %, {sp.delay[0]}-"
                                  f"{sp.delay[1]} samples of delay."}


def step_times(arm, plant, spec: tuple, records: list, limit) -> dict:
    """Median and p99 step time (s) of one controller against its period, over the runs ``records``.

    MPCs: their solver statistics of the runs (p99: the worse manoeuvre). Linear designs: the
    controller call, timed one by one on the first :data:`TIMED_CALLS` states of the first run (the
    sensor model excluded), on the design it was run with.
    """
    import time

    from flexcontrol import build_controller
    from flexcontrol.model.plant import state_map

    r0 = records[0]
    period = 1.0 / r0["rate_hz"] if math.isfinite(r0["rate_hz"]) and r0["rate_hz"] > 0 else math.nan
    tr0 = r0["trajectory"]
    out = {"period_s": period, "median_s": math.nan, "p99_s": math.nan, "late": None, "fallbacks": None,
           "grid_s": float(tr0.t[1] - tr0.t[0]) if tr0 is not None and len(tr0.t) > 1 else 0.0}
    if r0["solver"]:
        st = [r["solver"] for r in records if r["solver"]]
        out.update(median_s=st[0].get("median_step_s", math.nan), p99_s=max(s.get("p99_step_s", math.nan) for s in st),
                   late=sum(int(s.get("late", 0)) for s in st), fallbacks=sum(int(s.get("fallbacks", 0)) for s in st))
    elif r0["trajectory"] is not None:
        name, _, opts = spec
        ctrl = build_controller(name, arm, target=r0["man"].target, torque_limit=limit, **opts)
        S, tr = state_map(ctrl.arm, plant), r0["trajectory"]
        n = min(TIMED_CALLS, len(tr.t) - 1)
        ys = [S @ tr.x[k] for k in range(n)]
        ys = [y if ctrl.sensor is None else ctrl.sensor(float(tr.t[k]), y) for k, y in enumerate(ys)]
        if hasattr(ctrl.controller, "reset"):
            ctrl.controller.reset()
        dt = np.empty(n)
        for k in range(n):
            t0 = time.perf_counter()
            ctrl.controller(float(tr.t[k]), ys[k])
            dt[k] = time.perf_counter() - t0
        out.update(median_s=float(np.median(dt)), p99_s=float(np.percentile(dt, 99)))
    out["feasible"] = bool(out["p99_s"] <= out["period_s"]) if math.isfinite(out["p99_s"]) else None
    return out


def timing_table(runs, timing: dict) -> dict:
    rows = []
    for r in runs:
        t = timing[r["label"]]
        rows.append([r["label"], f"{r['rate_hz']:g}" if math.isfinite(r["rate_hz"]) else "-", _ms(t["period_s"]),
                     _ms(t["median_s"]), _ms(t["p99_s"]),
                     "-" if t["feasible"] is None else ("yes" if t["feasible"] else "NO"),
                     "-" if t["late"] is None else str(t["late"]), "-" if t["fallbacks"] is None else str(t["fallbacks"])])
    return {"id": "timing", "title": "Real-time feasibility: step time of each controller against its sample period",
            "columns": ["controller", "rate (Hz)", "sample period (ms)", "step median (ms)", "step p99 (ms)",
                        "p99 within the period", "late steps (MPC)", "solver fallbacks (MPC)"],
            "rows": rows,
            "note": f"Measured in this run, on this machine under its load ({_load()}). MPCs: the solver's step time over the "
                    "run (median on the large manoeuvre, p99 on the worse of the two), late steps: feedback later than "
                    f"one period; linear designs: the controller call timed on {TIMED_CALLS} recorded states. A "
                    "controller whose p99 step exceeds its period is not recommended."}


def _load() -> str:
    """The machine's load while timing: 1-minute load average and CPU count."""
    import os

    try:
        return f"load average {os.getloadavg()[0]:.2g} on {os.cpu_count()} CPUs"
    except (OSError, AttributeError):
        return f"{os.cpu_count()} CPUs"


def _tie_window(a, b) -> float:
    """How close two settling times must be to tie, s: one sample period of the slower-rate controller (it cannot
    act in between) plus the simulator's sample, on whose grid both times are read."""
    return (max(a["timing"]["period_s"], b["timing"]["period_s"])
            + max(a["timing"].get("grid_s", 0.0), b["timing"].get("grid_s", 0.0)))


def _tied_settling(a, b) -> bool:
    return abs(a["metrics"]["tip_settling_time_s"] - b["metrics"]["tip_settling_time_s"]) <= _tie_window(a, b) * (1 + 1e-9)


def _t(r) -> str:
    """A settling time to the resolution of the controller's sample period (ms at 1 kHz)."""
    v, per = r["metrics"]["tip_settling_time_s"], r["timing"]["period_s"]
    if not math.isfinite(v):
        return "never"
    return f"{v:.{max(0, -math.floor(math.log10(per))) if math.isfinite(per) and per > 0 else 3}f}"


def _tied(x: float, y: float, floor: float) -> bool:
    """Within :data:`REL_TOL` of the larger, or within ``floor``."""
    return abs(x - y) <= max(REL_TOL * max(abs(x), abs(y)), floor)


def _vib(r) -> float:
    return r["metrics"]["residual_vibration_m"]


def _least_vibration(runs) -> tuple[list, str]:
    """The runs tied for the least residual vibration, and the sentence that says so."""
    best = min(runs, key=_vib)
    tied = [r for r in runs if _tied(_vib(r), _vib(best), VIBRATION_FLOOR)]
    vals = ", ".join(f"{r['label']} {_mm(_vib(r))} mm" for r in sorted(tied, key=_vib))
    if len(tied) == 1:
        return tied, f"the least residual vibration is {best['label']}'s ({_mm(_vib(best))} mm)"
    return tied, (f"tie for the least residual vibration: {vals} (within {100 * REL_TOL:g} % or "
                  f"{1e6 * VIBRATION_FLOOR:g} µm of each other)")


def choose(runs) -> tuple[dict | None, str]:
    """The controller to recommend among passing runs (each with its ``timing``), and why; None on a tie.

    Not recommended: a controller whose p99 step time exceeds its period. Then the fastest tip
    settling wins unless another settles within one sample period of it (a tie); a tie on settling
    is broken by a residual vibration lower beyond the tolerances, else no controller is recommended.
    """
    ok = sorted((r for r in runs if r["timing"]["feasible"] is not False), key=lambda r: r["metrics"]["tip_settling_time_s"])
    if not ok:
        return None, "no passing controller runs in real time" + _not_real_time(runs, None)
    lead = ok[0]
    tied = [r for r in ok if _tied_settling(r, lead)]
    times = ", ".join(f"{r['label']} {_t(r)} s" for r in tied)
    slow = _not_real_time(runs, lead)
    if len(tied) == 1:
        nxt = f"; the next, {ok[1]['label']}, {_t(ok[1])} s" if len(ok) > 1 else ""
        return lead, f"use {lead['label']}: it settles first ({_t(lead)} s{nxt})" + slow
    per = f"{1e3 * max(_tie_window(r, lead) for r in tied):.3g} ms (a sample period and a simulator step)"
    best, vib_text = _least_vibration(tied)
    if len(best) == 1:
        return best[0], (f"use {best[0]['label']}: tie on tip settling ({times}: within {per}) broken by "
                         f"residual vibration, where {vib_text}" + slow)
    return None, f"no single choice: tie on tip settling ({times}: within {per}) and {vib_text}" + slow


def _not_real_time(runs, lead) -> str:
    """The passing controllers at least as fast as ``lead`` (within its sample period) that exceed their own
    period: why they are not chosen."""
    slow = [r for r in runs if r["timing"]["feasible"] is False
            and (lead is None or r["metrics"]["tip_settling_time_s"] <= lead["metrics"]["tip_settling_time_s"]
                 + _tie_window(r, lead))]
    return "".join(f"; {r['label']} settles as fast or faster ({_t(r)} s) but is not "
                   f"recommended: its p99 step time {_ms(r['timing']['p99_s'])} ms exceeds its "
                   f"{_ms(r['timing']['period_s'])} ms sample period" for r in slow)


def _tip_error_figure(arm, runs_by_man):
    plt = pyplot()
    fig, axes = plt.subplots(1, len(runs_by_man), figsize=(6.7, 3.6), layout="constrained", sharey=True)
    for ax, (label, runs) in zip(np.atleast_1d(axes), runs_by_man.items()):
        for r in runs:
            tr = r["trajectory"]
            if tr is None:
                continue
            goal = arm.tip_position(np.r_[r["man"].target, np.zeros(arm.nq - 2)])
            e = np.hypot(*(tr.tip - goal).T)
            ax.semilogy(tr.t, np.maximum(1e3 * e, 1e-4), **style_for(r["label"], linewidth=0.9, n=len(tr.t)), label=r["label"])
            if r["outcome"] not in ("settled", "not settled"):
                ax.plot(tr.t[-1:], [max(1e3 * e[-1], 1e-4)], "x", color=color_for(r["label"]), ms=8, mew=2)
        ax.axhline(1.0, color="0.3", ls="--", lw=0.8)
        ax.set(xlabel="time (s)", title=f"{label} manoeuvre")
    np.atleast_1d(axes)[0].set_ylabel("tip distance to target (mm)")
    figure_legend(fig, ncol=3)
    return fig


def _torque_figure(runs, limit):
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(6.7, 4.4), layout="constrained", sharex=True)
    for r in runs:
        tr = r["trajectory"]
        if tr is None:
            continue
        for i in range(2):
            ax[i].step(tr.t, tr.u[:, i], where="post", **style_for(r["label"], linewidth=0.8, n=len(tr.t)), label=r["label"])
    for i in range(2):
        for s in (-1, 1):
            ax[i].axhline(s * limit[i], color="0.3", ls="--", lw=0.8)
        ax[i].set(ylabel=rf"$\tau_{i + 1}$ (N m)")
    ax[1].set_xlabel("time (s)")
    figure_legend(fig, ncol=3)
    return fig


def _modal_peaks(plant, design, trajectory) -> np.ndarray:
    """Largest ``max_x |phi_ij(x)| |delta_ij|`` per link (m) that the design model sees along a run."""
    from flexcontrol.model.plant import state_map

    q = (state_map(design, plant) @ trajectory.x.T).T[:, :design.nq]
    out, col = [], 2
    for md in design.modes:
        shape = np.max(np.abs(md.shape(np.linspace(0.0, md.length, 201))), axis=1)
        out.append(float(np.max(np.abs(q[:, col:col + md.n]) * shape)) if len(q) else 0.0)
        col += md.n
    return np.array(out)


def why_identical(arm, plant, group: list[int], runs_by_man: dict, limit) -> str:
    """Why the controllers of ``group`` ran identically: their largest torque difference and, for
    variants without a deflection bound, the bound against the largest modal deflection reached."""
    from flexcontrol import build_controller

    labels = [CONTROLLERS[i][1] for i in group]
    du = max(float(np.max(np.abs(runs[i]["trajectory"].u - runs[group[0]]["trajectory"].u)))
             if runs[i]["trajectory"].u.shape == runs[group[0]]["trajectory"].u.shape else math.inf
             for runs in runs_by_man.values() for i in group)
    text = (f"{' and '.join(labels)} run identically: the same numbers in every column on both manoeuvres, "
            + ("and the same torques at every sample" if du == 0 else f"torques within {du:.2g} N m at every sample"))
    unbounded = [i for i in group if CONTROLLERS[i][2].get("modal_deflection", "model") is None]
    if unbounded and len({CONTROLLERS[i][0] for i in group}) == 1:
        name, _, _ = CONTROLLERS[group[0]]
        man = runs_by_man["large"][group[0]]["man"]
        ctrl = build_controller(name, arm, target=man.target, torque_limit=limit)
        bound = np.asarray(ctrl.design.problem.constraints.modal_deflection, dtype=float)
        peak = np.max([_modal_peaks(plant, ctrl.arm, runs[i]["trajectory"]) for runs in runs_by_man.values()
                       for i in group], axis=0)
        verb = "never binds" if np.all(peak < bound) else "is reached"
        text += (f". The deflection bound {verb}: the largest modal deflection the design model sees, max|φ|·|δ|, "
                 f"is {' / '.join(f'{1e3 * v:.3g}' for v in peak)} mm (links 1 / 2) against the bound "
                 f"{' / '.join(f'{1e3 * v:.3g}' for v in bound)} mm")
    return text


def _findings(runs_by_man: dict, merged_by_man: dict, reasons: list[str]) -> list:
    out = []
    for label, runs in merged_by_man.items():
        tid = f"metrics-{label}"
        passed = sorted((r for r in runs if r["passed"]), key=lambda r: r["metrics"]["tip_settling_time_s"])
        if passed:
            _, text = choose(passed)
            out.append({"text": f"For the {label} manoeuvre ({len(passed)} of {len(runs)} pass) {text}",
                        "refs": [tid, "timing", "tip_error"], "headline": True})
            ranking = ", ".join(f"{r['label']} ({_t(r)} s)" for r in passed)
            out.append({"text": f"On the {label} manoeuvre the passing controllers settle, fastest first: {ranking}; "
                                + _least_vibration(passed)[1], "refs": [tid, "tip_error"]})
        else:
            out.append({"text": f"No controller passes the {label} manoeuvre", "refs": [tid], "headline": True})
        groups: dict = {}
        for r in runs:
            if not r["passed"]:
                groups.setdefault(_short(r["reason"]), []).append(r["label"])
        for reason, labels in groups.items():
            out.append({"text": f"On the {label} manoeuvre {', '.join(labels)} fail{'s' if len(labels) == 1 else ''}: "
                                f"{reason}", "refs": [tid]})
    out += [{"text": t, "refs": [f"metrics-{lb}" for lb in runs_by_man]} for t in reasons]
    linear = [r for r in merged_by_man["large"] if r["margins"] is not None and r["margins"].success]
    if linear:
        gm = min(min(c.gain_margin_upper for c in r["margins"].channels.values()) for r in linear)
        pm = min(min(c.phase_margin_deg for c in r["margins"].channels.values()) for r in linear)
        out.append({"text": "On its design model every linear loop (the linear designs, the MPCs' unconstrained laws) "
                            f"keeps an upper gain margin of at least {gm:.3g} and a "
                            f"phase margin of at least {pm:.3g} deg on each torque channel of its sampled loop", "refs": ["loops"]})
        ops = [r for r in linear if r.get("on_plant") is not None]
        bad = [r["label"] for r in ops if not r["on_plant"].stable]
        if ops:
            out.append({"text": (f"On the undamped check plant with {ops[0]['on_plant'].plant_modes} modes per link "
                                 + (f"{len(bad)} of {len(ops)} linear loops are unstable ({', '.join(bad)}): spillover"
                                    if bad else f"all {len(ops)} linear loops stay stable")),
                        "refs": ["loops"], "headline": bool(bad)})
    rt = [r for r in merged_by_man["large"] if r["timing"]["feasible"] is not None]
    late = [r for r in rt if not r["timing"]["feasible"]]
    share = max((r for r in rt if r["timing"]["feasible"]), key=lambda r: r["timing"]["p99_s"] / r["timing"]["period_s"],
                default=None)
    text = ("Real time (p99 step time against the sample period): "
            + (", ".join(f"{r['label']} exceeds it ({_ms(r['timing']['p99_s'])} > {_ms(r['timing']['period_s'])} ms)"
                         for r in late) + "; " if late else "")
            + ("every other controller fits it" if late else "every controller fits it")
            + (f", with at most {100 * share['timing']['p99_s'] / share['timing']['period_s']:.2g} % of its period "
               f"({share['label']})" if share else ""))
    out.append({"text": text, "refs": ["timing"]})
    return out


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Every controller on both manoeuvres (see the module docstring); files go to ``out_dir``."""
    out_dir = Path(out_dir)
    plant, limit, mans = plant_for(arm), torque_limit(arm), manoeuvres(quick)
    runs_by_man = run_all(arm, plant, mans, limit, progress)
    for label, runs in runs_by_man.items():
        for r in runs:
            r["man"] = mans[label]
    groups = identical_groups(runs_by_man)
    timing = {}
    for i, spec in enumerate(CONTROLLERS):
        t = step_times(arm, plant, spec, [runs_by_man["large"][i], *(runs[i] for lb, runs in runs_by_man.items()
                                                                      if lb != "large")], limit)
        timing[spec[1]] = t
        for runs in runs_by_man.values():
            runs[i]["timing"] = t
    for g in groups:  # a merged record is feasible only if every member is
        worst = max((timing[CONTROLLERS[i][1]] for i in g), key=lambda t: (t["p99_s"] - t["period_s"]) if
                    math.isfinite(t["p99_s"]) else -math.inf)
        for runs in runs_by_man.values():
            runs[g[0]]["timing"] = worst
    merged_by_man = {label: merged(runs, groups) for label, runs in runs_by_man.items()}
    reasons = [why_identical(arm, plant, g, runs_by_man, limit) for g in groups if len(g) > 1]
    tables = [metrics_table(label, mans[label], runs) for label, runs in merged_by_man.items()] + [
        timing_table(runs_by_man["large"], timing), loop_table(runs_by_man)]
    figures = [*save_figure_pair(_tip_error_figure(plant, merged_by_man), out_dir, "tip_error"),
               *save_figure_pair(_torque_figure(merged_by_man["large"], limit), out_dir, "torques")]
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
    metrics.update({f"{slug(lb)}_step_p99_s": t["p99_s"] for lb, t in timing.items()})
    # per controller, for the recommendation that weighs these against the Monte Carlo (flexcontrol.studies.recommend)
    metrics.update({f"{label}_{slug(r['label'])}_passed": int(bool(r["passed"])) for label, runs in runs_by_man.items()
                    for r in runs})
    metrics.update({f"{slug(lb)}_period_s": t["period_s"] for lb, t in timing.items()})
    metrics.update({f"{slug(lb)}_real_time": int(t["feasible"]) for lb, t in timing.items() if t["feasible"] is not None})
    progress(1, 1, "done")
    same = "; ".join(" and ".join(CONTROLLERS[i][1] for i in g) for g in groups if len(g) > 1)
    summary = (f"{len(CONTROLLERS)} controllers, each designed on the explicit {'+'.join(str(m.n) for m in arm.modes)}-mode "
               f"model with its default design, run on the {PLANT_SPEC} plant (the exact model with three modes per "
               f"link) on a small ({SMALL_STEP:g} rad) and a large joint manoeuvre, all with the torque limit "
               f"{limit} N m. Linear designs run at their 1 kHz design rate, the MPCs at their own rate with the torque "
               "held in between. A controller is recommended only if it passes, its p99 step time fits its sample "
               "period, and it is ahead by more than a tie (one sample period and one simulator step in settling time, "
               f"{100 * REL_TOL:g} % or {1e6 * VIBRATION_FLOOR:g} µm in residual vibration)."
               + (f" Identical runs share one row and one curve: {same}." if same else ""))
    captions = {"tip_error": "Tip distance to the target (log scale, floored at 0.1 µm; dashed: the 1 mm band; x: the run "
                             "ended early).",
                "torques": f"Joint torques on the large manoeuvre (dashed: the limits {limit} N m)."}
    return StudyResult(name=NAME, title=TITLE, summary=summary, figures=figures, tables=tables, metrics=metrics,
                       success=True, status="success", message="compared", data=data, captions=captions,
                       findings=_findings(runs_by_man, merged_by_man, reasons))


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
