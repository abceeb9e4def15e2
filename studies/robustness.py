"""Robustness: a Monte Carlo of every controller on plants and loops that differ from the design.

Each controller is designed once, on the nominal explicit model, with its default design, and run
unchanged through the same rest-to-rest manoeuvre (``START`` -> ``TARGET`` rad) on random plants
and loops drawn from these distributions (all independent):

=========================  =========================================================
payload mass               nominal + U(-0.1, +0.1) kg (at least 0); inertia with it
flexural rigidity EI       x U(0.9, 1.1), each link on its own
hub inertias               x U(0.8, 1.2), each hub on its own
modal damping              zeta ~ U(0, 0.02) for every plant mode
plant model                ``MC_MODEL``, 3 modes per link (p = 0.8) or 4 (p = 0.2)
torque gain                x U(0.9, 1.1) on each actuator (the controller does not know)
delay                      ``DELAY_S`` of loop delay with p = 0.5 (1 ms, every controller)
sensor noise (LQG)         a new noise seed per run
=========================  =========================================================

The Monte Carlo plants are the exact model without the links' axial shortening
(``MC_MODEL``): the shortening's quartic kinetic energy makes each evaluation of the model four
times dearer (2.1 against 0.53 us a state with three modes per link; every drawn plant shares its
mode count's compiled library, :mod:`flexcontrol.model.parametric`). The
manoeuvre is slow: at 1 rad/s of shoulder rate the first flexible frequency with the joints held
is 0.442 Hz with the shortening and 0.427 Hz without (0.438 Hz at rest; the model-fidelity
study), so the omission shifts it by 3.5 %; the planned moves on plant corners below use the
exact model with the shortening.

NMPC-RTI runs as its generated C code in this process (:mod:`flexcontrol.mpc.compiled_rti`): the
same linearisation, condensing, DAQP solve, warm start and fallback as the Python controller,
whose torques it matches to about 1e-12 N m; on a drawn plant the ten runs of a case give the same
outcomes and metrics to 5e-11 relative, in about half the time per run.

The plants are common to all controllers (plant k is the same draw for each: common random
numbers). A case is one controller on one drawn plant (the plant parameters are the case), with
``DRAWS`` loop draws (torque gain, delay, noise seed) inside it; ``runs = cases x DRAWS``.

Equal terms: every loop runs its input/output at ``LOOP_RATE`` (1 kHz), the rate of the linear
designs; a slower controller (the MPCs, 100 Hz) is evaluated on every ``LOOP_RATE / rate``-th
loop sample and its torque held in between. The delay is one loop sample, ``DELAY_S`` seconds,
for every controller (not one sample of each controller's own period, which made it ten times
longer for the MPCs).
Every draw comes from ``numpy.random.SeedSequence(SEED)`` keyed by the case, so results are bit
for bit the same from run to run, across executors and after a resumed sweep (no wall times are
stored). Outcomes (:func:`flexcontrol.studies.setup.classify`): settled (tip within 1 mm of its
target and staying, before the end), not settled, unstable (diverging on a valid model),
model-invalid (the plant left its model's validity region: never counted as instability) and
failed (solver or integrator failure).

Plans on perturbed plants (:func:`plan_comparison`, deterministic): a planned tip move (the 45
degree diagonal over 0.4 to 0.8 of the arm's reach in ``PLAN_MOVE`` s) on five plant corners,
each the exact model with 3 modes per link: nominal, payload -0.1 / +0.1 kg, EI of both links
-10 / +10 %. Three ways to make the move: the nonlinear stable inversion (fixed timing, so both
plans share one desired tip(t)) and rigid computed torque, each replayed with the time-varying
LQR designed along it (:func:`flexcontrol.planning.plan_lqr`), and input shaping (ZVD on the
default LQR, the registry's ``shaped``) moving the joints to the end point's configuration.
Metrics: tip RMS along the path during the move (the plans only), the time from the move start
after which the tip stays within ``PLAN_BAND`` of the end point, and the largest distance from
it after the move.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import numpy as np

from flexcontrol.studies.framework import StudyResult, run_cases, save_figure_pair, save_table_csv
from flexcontrol.studies.loops import DELAY_S, LOOP_RATE, PerturbedLoop, loop_controller  # noqa: F401 (re-exported)
from flexcontrol.studies.recommend import wilson_interval
from flexcontrol.studies.setup import OUTCOMES, classify, slug
from flexcontrol.viz.plotting import PALETTE, figure_legend, pyplot, style_for

NAME = "robustness"
TITLE = "Robustness: Monte Carlo over plants and loops, and planned moves on plant corners"
SWEEPS = True  # its cases spread over the pool (flexcontrol.studies.batch)
QUICK_COST = 3.0  # the quick variant, serial in one worker of `study all --quick`: about model fidelity's

START, TARGET = (0.0, 0.3), (0.2, 0.5)
DURATION = (3.0, 4.0)
SEED = 20241215
#: Integrator of the Monte Carlo runs: fixed-step RK4 with the plant's own step (as many steps per sample as the
#: plant's highest mode needs, :func:`flexcontrol.sim.simulator.rk4_substeps`, whatever the controller's rate), so
#: that a 100 Hz MPC and a 1 kHz design are integrated alike: the runs compare controllers, not integrators.
METHOD = "rk4"
#: Fewest RK4 steps per loop sample: 1, so the plant's step rule alone sets the step.
MIN_SUBSTEPS = 1
#: Torque limit of the simulator and the MPC constraints, N m.
TORQUE_LIMIT = (2.0, 1.0)
#: (registry name, label, family); families set the Monte Carlo size.
CONTROLLERS = (("pd", "joint PD", "linear"), ("place", "pole placement", "linear"), ("lqr", "LQR", "linear"),
               ("dlqr", "DLQR", "linear"), ("lqg", "LQG", "linear"), ("lmpc", "linear MPC", "mpc"),
               ("nmpc-rti", "NMPC-RTI", "mpc"))
#: Model kind of the Monte Carlo plants (see the module docstring: the cost of compiling every drawn
#: plant with the axial shortening).
MC_MODEL = "exact-no-shortening"
#: Plants per controller (quick, full) and loop draws per plant: linear 100 x 10 = 1000 runs, MPC 20 x 10 = 200.
PLANTS = {"linear": (2, 100), "mpc": (1, 20)}
DRAWS = (3, 10)


def draw_plant(nominal: dict, rng: np.random.Generator) -> dict:
    """Plant parameters (the ``ArmParameters.to_dict`` layout) and mode count drawn from the distributions."""
    p = json.loads(json.dumps(nominal))
    pay = p["payload"]
    m0 = float(pay["mass"])
    m = max(0.0, m0 + rng.uniform(-0.1, 0.1))
    pay["inertia"] = float(pay.get("inertia", 0.0)) * (m / m0 if m0 > 0 else 0.0)
    pay["mass"] = m
    modes = 3 if rng.uniform() < 0.8 else 4
    for key in ("link1", "link2"):
        p[key]["flexural_rigidity"] = float(p[key]["flexural_rigidity"]) * rng.uniform(0.9, 1.1)
        p[key]["modes"] = modes
        p[key]["damping"] = [float(z) for z in rng.uniform(0.0, 0.02, modes)]
    for key in ("hub1", "hub2"):
        p[key]["inertia"] = float(p[key]["inertia"]) * rng.uniform(0.8, 1.2)
    return p


def make_cases(arm, quick: bool) -> list[dict]:
    i = 0 if quick else 1
    nominal = arm.parameters.to_dict()
    cases = []
    n = max(PLANTS[f][i] for f in PLANTS)
    # common random numbers: plant k is the same for every controller (fair comparison, one compile per plant)
    plants = [draw_plant(nominal, np.random.default_rng(np.random.SeedSequence(SEED, spawn_key=(k,)))) for k in range(n)]
    # plant by plant, so that a worker builds each drawn plant once for the controllers run on it
    for k in range(n):
        for c, (name, label, family) in enumerate(CONTROLLERS):
            if k < PLANTS[family][i]:
                cases.append({"controller": name, "label": label, "plant": plants[k], "plant_index": k,
                              "draws": DRAWS[i], "duration": DURATION[i], "seed": [SEED, c, k],
                              "design_parameters": nominal})
    return cases


@functools.lru_cache(maxsize=2)
def _plant(params_json: str):
    """A drawn plant (its model built and compiled once per worker process, for every controller)."""
    from flexcontrol import Arm, ArmParameters

    return Arm(ArmParameters.from_dict(json.loads(params_json)), model=MC_MODEL)


@functools.lru_cache(maxsize=8)
def _design(params_json: str, name: str):
    from flexcontrol import Arm, ArmParameters, build_controller

    arm = Arm(ArmParameters.from_dict(json.loads(params_json)))
    ctrl = build_controller(name, arm, target=TARGET, torque_limit=TORQUE_LIMIT)
    if name == "nmpc-rti":   # its generated C code: the same torques (to 1e-12 N m), a step in a tenth of the time
        from flexcontrol.mpc.compiled_rti import compiled_rti

        law = compiled_rti(ctrl.controller)
        if law is not None:
            ctrl = dataclasses.replace(ctrl, controller=law)
    return ctrl


def _one_run(ctrl, plant, man, rng) -> dict:
    from flexcontrol import simulate
    from flexcontrol.design import manoeuvre_metrics

    gain, delay = rng.uniform(0.9, 1.1, 2), bool(rng.uniform() < 0.5)
    sensor = ctrl.sensor
    if hasattr(sensor, "reseed"):
        sensor.reseed(int(rng.integers(2**31)))
    looped, loop = loop_controller(ctrl, gain, delay)
    loop.reset()
    q0 = np.zeros(plant.nq)
    q0[:2] = START
    tr = simulate(plant, q0, duration=man.duration, controller=looped, method=METHOD, substeps=MIN_SUBSTEPS)
    m = manoeuvre_metrics(plant, tr, man)
    keep = ("tip_settling_time_s", "residual_vibration_m", "tip_rms_error_m", "tip_overshoot_pct", "peak_deflection_m",
            "steady_offset_m", "peak_torque1_nm", "peak_torque2_nm")
    return {"outcome": classify(tr.status, m), "status": tr.status, "gain": gain.tolist(), "delay": delay,
            **{k: float(m[k]) for k in keep}}


def evaluate_case(case: dict) -> dict:
    """All draws of one controller on one plant (module level: runs in worker processes)."""
    from flexcontrol import Manoeuvre
    from flexcontrol.errors import FlexcontrolError

    try:
        ctrl = _design(json.dumps(case["design_parameters"], sort_keys=True), case["controller"])
    except FlexcontrolError:  # no design meets its rule on this arm: every run of it is a failure, by cause
        return {"controller": case["label"], "modes": case["plant"]["link1"]["modes"],
                "payload_kg": case["plant"]["payload"]["mass"],
                "runs": [{"outcome": "failed", "status": "design-failed"} for _ in range(case["draws"])]}
    plant = _plant(json.dumps(case["plant"], sort_keys=True))
    man = Manoeuvre(start=START, target=TARGET, duration=case["duration"], window=min(1.0, case["duration"] / 2))
    rng = np.random.default_rng(np.random.SeedSequence(case["seed"][0], spawn_key=tuple(case["seed"][1:]) + (1,)))
    runs = [_one_run(ctrl, plant, man, rng) for _ in range(case["draws"])]
    return {"controller": case["label"], "modes": case["plant"]["link1"]["modes"],
            "payload_kg": case["plant"]["payload"]["mass"], "runs": runs}


def summarise(results: list[dict]) -> dict:
    """``label -> {"runs", outcome counts, percentiles of settling time and residual vibration}``."""
    out = {}
    for r in results:
        s = out.setdefault(r["controller"], {"runs": 0, **{o: 0 for o in OUTCOMES}, "settling": [], "vibration": []})
        for run in r["runs"]:
            s["runs"] += 1
            s[run["outcome"]] += 1
            if run["outcome"] == "settled":
                s["settling"].append(run["tip_settling_time_s"])
            if run["status"] == "success":
                s["vibration"].append(run["residual_vibration_m"])
    for s in out.values():
        for key in ("settling", "vibration"):
            v = np.asarray(s.pop(key), dtype=float)
            s[f"{key}_p"] = [float(x) for x in np.percentile(v, (5, 50, 95))] if v.size else None
            s[f"{key}_all"] = v
    return out


def outcome_table(summary: dict) -> dict:
    rows = []
    for label, s in summary.items():
        st, vb = s["settling_p"], s["vibration_p"]
        rows.append([label, s["runs"], *[f"{100 * s[o] / s['runs']:.3g}" for o in OUTCOMES],
                     "-" if st is None else f"{st[0]:.3g} / {st[1]:.3g} / {st[2]:.3g}",
                     "-" if vb is None else f"{1e3 * vb[1]:.3g} / {1e3 * vb[2]:.3g}",
                     "{:.3g}-{:.3g}".format(*(100 * v for v in wilson_interval(s["settled"], s["runs"])))])
    return {"id": "outcomes", "title": "Monte Carlo outcomes per controller (percent of runs) and metric distributions",
            "columns": ["controller", "runs", *[f"{o} (%)" for o in OUTCOMES], "tip settling p5 / p50 / p95 (s)",
                        "residual vibration p50 / p95 (mm)", "settled, 95 % CI (%)"],
            "rows": rows,
            "note": "runs: closed-loop runs of the controller (plants x loop draws). The outcome columns are percentages "
                    "of those runs and sum to 100: settled, the tip within 1 mm of its target and staying there before "
                    "the end; not settled, the run completed but the tip did not stay within 1 mm; unstable, the run "
                    "diverged on a valid model; model-invalid, the plant left its model's validity region (not counted "
                    "as instability); failed, the solver or integrator failed or no design met its rule. Tip settling: "
                    "5th, 50th and 95th percentiles over the settled runs; residual vibration: RMS of the tip about its "
                    "final mean over the last second, median and 95th percentile over the runs that completed. Settled, 95 % CI: "
                    "the Wilson score interval of the settled fraction."}


def figure(summary: dict):
    plt = pyplot()
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(6.7, 3.2), layout="constrained")
    labels = list(summary)
    y = np.arange(len(labels))
    left = np.zeros(len(labels))
    colors = {"settled": PALETTE[2], "not settled": PALETTE[3], "unstable": PALETTE[1], "model-invalid": PALETTE[4],
              "failed": "0.5"}
    hatches = {"settled": "", "not settled": "//", "unstable": "xx", "model-invalid": "..", "failed": "--"}
    for o in OUTCOMES:
        frac = np.array([100 * summary[lb][o] / summary[lb]["runs"] for lb in labels])
        if np.any(frac > 0):  # an outcome no run had is not drawn, nor named in the legend
            a0.barh(y, frac, left=left, color=colors[o], hatch=hatches[o], edgecolor="white", lw=0.3, label=o)
        left += frac
    a0.set(xlabel="runs (%)", title="outcomes", xlim=(0, 100))
    data = [summary[lb]["settling_all"] for lb in labels]
    keep = [i for i, d in enumerate(data) if len(d)]
    if keep:
        bp = a1.boxplot([data[i] for i in keep], positions=[y[i] for i in keep], orientation="horizontal",
                        widths=0.6, patch_artist=True, showfliers=True, medianprops={"color": "k"})
        for patch in bp["boxes"]:  # neutral boxes: the left panel's colours are the outcomes
            patch.set_facecolor("0.85")
    a1.set(xlabel="tip settling time of settled runs (s)", title="settling time")
    for a, names in ((a0, labels), (a1, [""] * len(labels))):  # one row per controller, named on the left
        a.set_yticks(y, names)
        a.set_ylim(len(labels) - 0.5, -0.5)
    figure_legend(fig, ncol=len(OUTCOMES))
    return fig


def _settled_se(s: dict) -> float:
    """Standard error of a settled fraction over ``s["runs"]`` runs (the Monte Carlo's sampling noise); the
    fraction is kept half a run away from 0 and 1, so that all or none of n runs still has an error."""
    n = s["runs"]
    p = min(max(s["settled"] / n, 0.5 / n), 1.0 - 0.5 / n)
    return float(np.sqrt(p * (1.0 - p) / n))


def settled_tie(a: dict, b: dict) -> bool:
    """True when two controllers' settled fractions differ by no more than two standard errors of the difference.

    Examples
    --------
    >>> settled_tie({"settled": 199, "runs": 200}, {"settled": 20, "runs": 20})
    True
    >>> settled_tie({"settled": 990, "runs": 1000}, {"settled": 800, "runs": 1000})
    False
    """
    diff = abs(a["settled"] / a["runs"] - b["settled"] / b["runs"])
    return diff <= 2.0 * float(np.hypot(_settled_se(a), _settled_se(b)))


def _pct(s: dict) -> str:
    return f"{100 * s['settled'] / s['runs']:.3g} %"


def _extreme(ranked: list, which: str) -> str:
    """The most (``which="most"``) or least robust controller, or the tie, with the numbers."""
    ends = ranked if which == "most" else ranked[::-1]
    tied = [(lb, s) for lb, s in ends if settled_tie(s, ends[0][1])]
    if len(tied) == 1:
        return f"{which} robust: {tied[0][0]} ({_pct(tied[0][1])} of {tied[0][1]['runs']} runs settle)"
    return (f"tie for the {which} robust: " + ", ".join(f"{lb} {_pct(s)} of {s['runs']}" for lb, s in tied)
            + " (within two standard errors of the Monte Carlo)")


def _findings(summary: dict) -> list:
    ranked = sorted(summary.items(), key=lambda kv: -kv[1]["settled"] / kv[1]["runs"])
    most = _extreme(ranked, "most")
    out = [{"text": most[0].upper() + most[1:] + "; settled fractions of all: " + ", ".join(
                        f"{lb} {_pct(s)}" for lb, s in ranked) + "; " + _extreme(ranked, "least"),
            "refs": ["outcomes", "monte_carlo"], "headline": True}]
    for label, s in ranked:
        if s["settling_p"] is not None and s["settled"] >= 0.5 * s["runs"]:
            p5, p50, p95 = s["settling_p"]
            out.append({"text": f"{label}'s tip settling time over its settled runs spans {p5:.3g} to {p95:.3g} s "
                                f"(median {p50:.3g} s)", "refs": ["outcomes", "monte_carlo"]})
    for label, s in summary.items():
        bad = {o: s[o] for o in ("unstable", "model-invalid", "failed") if s[o]}
        if bad:
            out.append({"text": f"{label}: " + ", ".join(f"{100 * n / s['runs']:.3g} % {o}" for o, n in bad.items()),
                        "refs": ["outcomes"]})
    return out


# ---------------------------------------------------------------------- planned moves on perturbed plants
#: Planned tip move: the 45 degree diagonal from PLAN_RADII[0] to PLAN_RADII[1] of the arm's reach in PLAN_MOVE s
#: (the tip-tracking study's move on the benchmark arm), and the time simulated after the move, s (quick, full).
PLAN_RADII = (0.4, 0.8)
PLAN_MOVE = 1.5
PLAN_SETTLE = (1.5, 2.5)
#: Settling band of the tip about the end point, m.
PLAN_BAND = 1e-3
#: Tip RMS errors within this fraction of each other tie: five deterministic plant corners do not rank
#: model errors more finely.
PLAN_REL_TOL = 0.10
#: The plan comparison's methods and its plant corners (each the exact model with 3 modes per link).
PLAN_METHODS = ("inversion + TVLQR", "computed torque + TVLQR", "input shaping (ZVD) + LQR")
PLAN_PLANTS = ("nominal", "payload -0.1 kg", "payload +0.1 kg", "EI -10 %", "EI +10 %")


def plan_path(arm):
    """The planned move (a :class:`flexcontrol.planning.TipPath`) scaled to ``arm``'s reach."""
    from flexcontrol.planning import line

    c = 0.5 ** 0.5 * sum(arm.lengths)
    return line((PLAN_RADII[0] * c, PLAN_RADII[0] * c), (PLAN_RADII[1] * c, PLAN_RADII[1] * c), PLAN_MOVE)


def plan_plants(arm) -> dict:
    """``{name: plant}`` for :data:`PLAN_PLANTS` (payload mass at least 0)."""
    from flexcontrol import Arm
    from flexcontrol.model.plant import plant_from_spec

    p = arm.parameters

    def links(f):
        return {f"link{i}": dataclasses.replace(getattr(p, f"link{i}"),
                                                flexural_rigidity=getattr(p, f"link{i}").flexural_rigidity * f)
                for i in (1, 2)}

    def payload(dm):
        return {"payload": dataclasses.replace(p.payload, mass=max(0.0, p.payload.mass + dm))}

    variants = [{}, payload(-0.1), payload(0.1), links(0.9), links(1.1)]
    return {name: plant_from_spec(Arm(dataclasses.replace(p, **v)), "exact:3") for name, v in zip(PLAN_PLANTS, variants)}


def arrival(t, tip, end, t_end: float) -> dict:
    """``settling_s``: the time from which the tip stays within :data:`PLAN_BAND` of ``end`` (inf if
    it ends outside); ``residual_m``: its largest distance from ``end`` from ``t_end`` on (m)."""
    from flexcontrol.design.metrics import settling_time

    t = np.asarray(t, dtype=float)
    d = np.linalg.norm(np.asarray(tip, dtype=float) - np.asarray(end, dtype=float), axis=1)
    after = t >= t_end
    return {"settling_s": float(t[0]) + settling_time(t, d, PLAN_BAND),
            "residual_m": float(np.max(d[after])) if np.any(after) else float("nan")}


def _plan_run(design, plan, gain, plant, settle, path) -> tuple:
    from flexcontrol.planning import track_plan

    tr, err = track_plan(design, plan, gain, settle=settle, plant=plant)
    row = {"status": tr.status}
    t = np.asarray(tr.t) - plan.t_pre
    if err:
        row.update(rms_m=err["tip_rms_move"], **arrival(t, tr.tip, path.end, plan.move_duration))
    return row, (t, np.asarray(tr.tip))


def plan_comparison(arm, quick: bool) -> dict:
    """Each of :data:`PLAN_METHODS` on each of :data:`PLAN_PLANTS`.

    Returns ``{"rows": {(method, plant): {"status", "rms_m", "settling_s", "residual_m"}}, "traces":
    {(method, plant): (t from the move start, tip)}, "plan": the inversion plan, "path"}``; the tip
    RMS is along the path during the move (not for shaping, whose tip does not follow the line),
    settling and residual vibration are measured from the move's start and end.
    """
    from flexcontrol import Arm, build_controller, simulate
    from flexcontrol.planning import computed_torque_plan, plan_inversion
    from flexcontrol.planning.paths import inverse_kinematics

    path = plan_path(arm)
    design = Arm(arm.parameters, model="exact")
    settle = PLAN_SETTLE[0 if quick else 1]
    inv = plan_inversion(design, path, retime=False)  # one desired tip(t) for both plans
    ct = computed_torque_plan(design, path, dt=inv.dt)
    th0, th1 = inverse_kinematics(arm.lengths, np.array([path.start, path.end]))
    shaped = build_controller("shaped", Arm(arm.parameters), target=tuple(th1), torque_limit=TORQUE_LIMIT)
    t_shaped = float(shaped.design.info["transition_s"])
    from flexcontrol.planning import plan_lqr

    # the LQR along each plan, designed once; its spillover check is reported, not warned about (the
    # LQR along the rigid plan, which is no trajectory of the flexible arm, fails it at any weight)
    gains = {m: plan_lqr(design, p, return_info=True, warn=False) if p.success else (None, None)
             for m, p in zip(PLAN_METHODS[:2], (inv, ct))}
    rows, traces = {}, {}
    for name, plant in plan_plants(arm).items():
        for method, plan in zip(PLAN_METHODS[:2], (inv, ct)):
            if plan.success:
                rows[(method, name)], traces[(method, name)] = _plan_run(design, plan, gains[method][0], plant,
                                                                         settle, path)
            else:
                rows[(method, name)] = {"status": f"plan {plan.status}"}
        q0 = np.zeros(plant.nq)
        q0[:2] = th0
        n = int(np.ceil((t_shaped + settle) * shaped.rate))
        tr = simulate(plant, q0, duration=n / shaped.rate, controller=shaped)
        row = {"status": tr.status, "transition_s": t_shaped}
        if tr.success:
            row.update(arrival(tr.t, tr.tip, path.end, t_shaped))
            traces[(PLAN_METHODS[2], name)] = (np.asarray(tr.t), np.asarray(tr.tip))
        rows[(PLAN_METHODS[2], name)] = row
    return {"rows": rows, "traces": traces, "plan": inv, "path": path, "shaped_transition_s": t_shaped,
            "feedback_checks": {m: info for m, (_, info) in gains.items()}}


def plan_table(comp: dict) -> dict:
    def mm(v):
        return "-" if v is None or not np.isfinite(v) else f"{1e3 * v:.3g}"

    rows = []
    for (method, plant), r in comp["rows"].items():
        rms = None if method == PLAN_METHODS[2] else r.get("rms_m")
        st = r.get("settling_s")
        rows.append([method, plant, r["status"], "n/a (joint move)" if method == PLAN_METHODS[2] else mm(rms),
                     "-" if st is None or not np.isfinite(st) else f"{st:.3g}", mm(r.get("residual_m"))])
    return {"id": "plans", "title": "Planned tip move on perturbed plants (exact model, 3 modes per link)",
            "columns": ["method", "plant", "status", "tip RMS along the path (mm)", "settled after (s)",
                        "largest distance from the end after the move (mm)"],
            "rows": rows,
            "note": (f"Settling: tip within {1e3 * PLAN_BAND:g} mm of the end point from then on, counted from the move "
                     f"start; input shaping moves in joint space (transition {comp['shaped_transition_s']:.3g} s, "
                     f"after which its distance is measured; the plans' from {PLAN_MOVE:g} s on). "
                     + _check_note(comp.get("feedback_checks", {})))}


def _check_note(checks: dict) -> str:
    """The spillover check of the LQR along each plan (:func:`flexcontrol.planning.plan_lqr`), in words."""
    out = []
    for method, info in checks.items():
        if not info or info.get("check_passed") is None:
            continue
        verdict = "passes" if info["check_passed"] else "fails"
        out.append(f"The LQR along the {method} plan {verdict} its spillover check on {info['check_plant']} "
                   f"(frozen-time growth {info['spillover_growth']:.3g} 1/s with {info['input_weight_scale']:g} "
                   "times its input weights).")
    return " ".join(out)


def plan_figure(comp: dict):
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(6.7, 2.9), layout="constrained", sharey=True)
    end = comp["path"].end
    for ax, plant in zip(axes, ("nominal", "payload +0.1 kg")):
        for method in PLAN_METHODS:
            tr = comp["traces"].get((method, plant))
            if tr is None:
                continue
            d = np.maximum(np.linalg.norm(tr[1] - end, axis=1), 1e-7)
            ax.semilogy(tr[0], 1e3 * d, label=method, **style_for(method, n=len(tr[0])))
        ax.axhline(1e3 * PLAN_BAND, color="0.5", lw=0.7, ls="--")
        ax.axvline(PLAN_MOVE, color="0.7", lw=0.7)
        ax.set(xlabel="time from the move start (s)", title=plant)
    axes[0].set_ylabel("tip distance from the end point (mm)")
    figure_legend(fig, ncol=3)
    return fig


def _range(lo: float, hi: float) -> str:
    return f"{lo:.3g}" if f"{lo:.3g}" == f"{hi:.3g}" else f"{lo:.3g} to {hi:.3g}"


def _plan_findings(comp: dict) -> list:
    rows = comp["rows"]

    def span(method, key, plants):
        v = [rows[(method, p)].get(key) for p in plants]
        v = [x for x in v if x is not None and np.isfinite(x)]
        return (min(v), max(v), len(v)) if v else None

    out = []
    inv, ct, sh = PLAN_METHODS
    nom, pays, eis = ["nominal"], PLAN_PLANTS[1:3], PLAN_PLANTS[3:]
    a, b = span(inv, "rms_m", nom), span(ct, "rms_m", nom)
    if a and b:
        out.append({"text": f"On the nominal plant with an unmodelled third mode per link, the inversion plan with "
                            f"feedback tracks the path within {1e3 * a[0]:.3g} mm RMS, rigid computed torque with the same "
                            f"feedback design within {1e3 * b[0]:.3g} mm", "refs": ["plans"], "headline": True})
    parts = []
    for label, plants in (("nominal", nom), ("payload ±0.1 kg", pays), ("EI ±10 %", eis)):
        ratios = [rows[(ct, p)].get("rms_m", np.nan) / rows[(inv, p)].get("rms_m", np.nan) for p in plants]
        ratios = [r for r in ratios if np.isfinite(r)]
        a = span(inv, "rms_m", plants)
        if ratios and a:
            parts.append(f"{label}: inversion {_range(1e3 * a[0], 1e3 * a[1])} mm, computed torque "
                         f"{_range(min(ratios), max(ratios))} times that")
    if parts:
        worse = None
        a, b = span(inv, "rms_m", pays), span(inv, "rms_m", eis)
        if a and b and abs(a[1] - b[1]) > PLAN_REL_TOL * max(a[1], b[1]):  # else a tie: no "worse" claimed
            worse = "payload" if a[1] > b[1] else "EI"
        out.append({"text": "Tip RMS along the path, plan with feedback, by plant: " + "; ".join(parts)
                            + ("" if worse is None else f" (of the two model errors tried, the {worse} error costs the "
                                                        "inversion plan more)"),
                    "refs": ["plans"]})
    spans = {m: span(m, "settling_s", PLAN_PLANTS) for m in PLAN_METHODS}
    if all(spans.values()):
        out.append({"text": "Arrival within 1 mm of the end point, from the move start, over the five plants: "
                            + ", ".join(f"{m} {_range(s[0], s[1])} s" for m, s in spans.items())
                            + f" (the shaped joint move lasts {comp['shaped_transition_s']:.3g} s)",
                    "refs": ["plans", "plans_tip"]})
    failed = [f"{m} on {p}: {r['status']}" for (m, p), r in rows.items() if r["status"] != "success"]
    if failed:
        out.append({"text": "Runs that did not complete: " + "; ".join(failed), "refs": ["plans"]})
    return out


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """The Monte Carlo (see the module docstring); case files go to ``out_dir/cases``."""
    out_dir = Path(out_dir)
    cases = make_cases(arm, quick)
    results = run_cases(cases, evaluate_case, out_dir=out_dir / "cases", progress=progress, label="Monte Carlo")
    summary = summarise(results)
    table = outcome_table(summary)
    comp = plan_comparison(arm, quick)
    ptable = plan_table(comp)
    figures = [*save_figure_pair(figure(summary), out_dir, "monte_carlo"),
               *save_figure_pair(plan_figure(comp), out_dir, "plans_tip")]
    data = [save_table_csv(table, out_dir / "outcomes.csv"), save_table_csv(ptable, out_dir / "plans.csv")]
    metrics = {f"{slug(lb)}_{slug(o)}_runs": s[o] for lb, s in summary.items() for o in OUTCOMES}
    metrics.update({f"{slug(lb)}_runs": s["runs"] for lb, s in summary.items()})
    n = sum(s["runs"] for s in summary.values())
    summary_text = (f"{n} closed-loop runs in all: each controller, designed once on the nominal explicit model, moves "
                    f"the arm from {START} to {TARGET} rad on plants drawn at random (payload, EI per link, hub "
                    "inertias, modal damping, 3 or 4 modes per link of the exact model without axial shortening) with random torque-gain errors, "
                    f"{1e3 * DELAY_S:g} ms of loop delay in half the runs and fresh sensor noise, every loop's input and output at "
                    f"{LOOP_RATE:g} Hz (the MPCs' torques held between their samples); torques saturated at {TORQUE_LIMIT} N m. "
                    f"Seed {SEED}; every run is reproducible from its case. Then a planned tip move "
                    f"({comp['path'].length:.3g} m in {PLAN_MOVE:g} s) on five plant corners (nominal, payload ±0.1 kg, "
                    "EI ±10 %, all with 3 modes per link): the nonlinear stable inversion and rigid computed torque, each "
                    "with the LQR designed along it, against input shaping on the LQR.")
    captions = {"monte_carlo": "Left: outcome of the Monte Carlo runs per controller; right: distribution of the tip "
                               "settling time (1 mm band) over the settled runs.",
                "plans_tip": "Tip distance from the end point of the planned move (log scale, floored at 0.1 µm; dashed: "
                             "the 1 mm band; grey: the move's end) on the nominal plant and with 0.1 kg more payload."}
    for (method, plant), r in comp["rows"].items():
        for key in ("rms_m", "settling_s"):
            if key in r and np.isfinite(r[key]):
                metrics[f"plan_{slug(method)}_{slug(plant)}_{key}"] = float(r[key])
    return StudyResult(name=NAME, title=TITLE, summary=summary_text, figures=figures, tables=[table, ptable], metrics=metrics,
                       success=True, status="success", message=f"{n} runs", seeds={"monte_carlo": SEED}, data=data,
                       captions=captions, findings=_findings(summary) + _plan_findings(comp))


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
