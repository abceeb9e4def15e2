"""Identification from measured joint data: arms that are not the preset, fitted from the preset.

A practitioner's check of :mod:`flexcontrol.identify`. Each true arm (``TRUE_ARMS``) differs from
the study's arm (the start of every fit) in EI per link, payload and modal damping, and, for
some, joint friction or hub inertias. A record of it is made as on a real arm: the excitation of
:func:`flexcontrol.identify.design_excitation` sized on the *start* arm (``RECORD`` s at ``STEP``
s), simulated open loop on a plant richer than the fit's model (``exact:3``, or the
finite-element arm ``fem:FEM_ELEMENTS`` when its extra is installed: damping proportional to
stiffness), read by :func:`flexcontrol.design.measurement_model` (white noise of
``ENCODER_NOISE`` rad, then ``ENCODER_BITS``-bit counts).

:func:`flexcontrol.identify.identify` fits EI per link, the payload mass and one damping ratio
(with friction: each joint's viscous and Coulomb friction; with other hubs: their inertias) on
the start arm's own model (explicit, two modes per link on the preset), at most
``MAX_EVALUATIONS`` simulations (``FRICTION_EVALUATIONS`` with friction). Each fit is a case of
:func:`run_cases` (pool, Dask, resume); the quick variant fits arm (a) on a shorter record.

Arms (c) (friction) and (e) (hub inertias) are fitted on the exact model without shortening with
``FRICTION_FIT_MODES`` modes per link, from the start arm's numbers, and checked; their twins (c')
and (e') on the start arm's model are reported, not checked. With those unknowns the explicit
two-mode model's truncation error is absorbed by EI2 and the payload: (c') came out 10 % high and
low on them, where a record of the explicit model itself is recovered to 0.01 %. A fit model at
least as rich as the plant recovers every unknown.

The purpose of a fit is a better controller: for each arm the default LQR is designed on the
fitted arm, on the true parameters and on the start arm (all with the start arm's model, without
joint friction, which a linear design would take for its smoothing slope at rest), and each runs
the rest-to-rest move ``MOVE`` on the true plant (tip settling time, residual vibration).

Checks on the arms recorded on ``exact:3`` (``TOLERANCES``): EI within 3 %, payload 5 %, damping
30 %, friction coefficients 30 %, hub inertias 3 % (an inertia enters the frequencies as EI does,
through a square root). The explicit fit model carries the exact plant's model error, about 1 % on
EI and 2 % on the payload with a 20 s record (``flexcontrol.identify.fit``): the tolerances are a
few times it; damping and friction dissipate little energy over a record, so they absorb model
error first (30 %). The finite-element arm is reported, not checked (``CHECKED_PLANT``): its
stiffness-proportional damping is not one modal ratio (not judged at all). A design from the
fitted arm passes when it settles the tip on the true plant within ``SETTLE_TOL`` of the true
parameters' design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from flexcontrol.studies.framework import StudyError, StudyResult, run_cases, save_figure_pair, save_table_csv

NAME = "identification"
TITLE = "Identification from measured joint data"
SWEEPS = True  # its fits spread over the pool (flexcontrol.studies.batch)
QUICK_COST = 2.0  # the quick variant, serial in one worker of `study all --quick`

#: Record length (quick, full), s, and sample interval, s.
RECORD = (6.0, 8.0)
STEP = 1e-3
#: Simulations allowed per fit (quick, full), and per fit with joint friction (eight unknowns, nine
#: simulations an iteration): the budget that bounds the study's wall time.
MAX_EVALUATIONS = (50, 150)
FRICTION_EVALUATIONS = 150
#: Encoder: bits per turn and white noise before quantisation, rad (about one count).
ENCODER_BITS = 16
ENCODER_NOISE = 1e-4
#: Plant of the records (the finite-element arm's elements per link for the arm that uses it).
PLANT = "exact:3"
FEM_ELEMENTS = 4
#: Records from plants of this kind are checked against the tolerances; others are reported only.
CHECKED_PLANT = "exact"
#: Modes per link of the friction arm's fit model (see the module: with joint friction, the
#: explicit two-mode model's truncation error is absorbed by EI2 and the payload).
FRICTION_FIT_MODES = 3
#: Relative tolerance of each kind of unknown (the part of its name after the dot).
TOLERANCES = {"flexural_rigidity": 0.03, "mass": 0.05, "damping": 0.30, "viscous": 0.30, "coulomb": 0.30,
              "inertia": 0.03}
#: The validation move (rad), its duration and final window (s), and the settling-time tolerance
#: of the fitted arm's design against the true arm's: relative, and at least SETTLE_FLOOR s.
MOVE = ((0.0, 0.0), (0.3, 0.3))
MOVE_DURATION, MOVE_WINDOW = 4.0, 1.0
SETTLE_TOL, SETTLE_FLOOR = 0.10, 0.02
#: Seed of the encoder noise (each arm adds its index).
SEED = 20240611
#: The unknowns in table order.
UNKNOWNS = ("link1.flexural_rigidity", "link2.flexural_rigidity", "payload.mass", "damping", "joint1.viscous",
            "joint1.coulomb", "joint2.viscous", "joint2.coulomb", "hub1.inertia", "hub2.inertia")
#: The three designs of the validation, in table order.
DESIGNS = ("fitted", "true", "start")


@dataclass(frozen=True)
class TrueArm:
    """A true arm as changes to the start arm.

    Attributes
    ----------
    key, label : str
        Short name and description.
    ei : (float, float)
        Factors on the start arm's EI of link 1 and link 2.
    payload : float
        Factor on the start payload mass (or on a tenth of link 2's mass where it has none).
    damping : float
        Modal damping ratio of every mode (of the first mode of each link on the finite-element arm).
    friction : ((float, float), (float, float)) or None
        Viscous (N m s/rad) and Coulomb (N m) friction of joint 1 and joint 2; fitted when given.
    plant : str
        Plant specification of the record.
    fit : str or None
        Fit model ``KIND:N`` built from the start arm's parameters (None: the start arm's own).
    judged : bool
        Whether the arm's estimates and design are checks (False: reported beside a judged twin).
    hubs : (float, float) or None
        Factors on the start hub inertias (then estimated).
    """

    key: str
    label: str
    ei: tuple[float, float]
    payload: float
    damping: float
    friction: tuple[tuple[float, float], tuple[float, float]] | None = None
    plant: str = PLANT
    fit: str | None = None
    judged: bool = True
    hubs: tuple[float, float] | None = None


#: The true arms: (a) is the quick variant's.
TRUE_ARMS = (
    TrueArm("a", "EI2 x0.85, payload x1.5, damping 0.01", (1.0, 0.85), 1.5, 0.01),
    TrueArm("b", "EI1 x1.25, payload x0.5, damping 0.005", (1.25, 1.0), 0.5, 0.005),
    TrueArm("c", "EI1 x0.9, payload x1.2, damping 0.01, joint friction; fitted on exact-no-shortening:3",
            (0.9, 1.0), 1.2, 0.01, ((0.004, 0.003), (0.001, 0.001)), fit=f"exact-no-shortening:{FRICTION_FIT_MODES}"),
    TrueArm("c'", "as (c), fitted on the start arm's model", (0.9, 1.0), 1.2, 0.01,
            ((0.004, 0.003), (0.001, 0.001)), judged=False),
    TrueArm("d", "as (a)", (1.0, 0.85), 1.5, 0.01, plant=f"fem:{FEM_ELEMENTS}"),
    TrueArm("e", "as (a), hub inertias x0.8 and x1.25; fitted on exact-no-shortening:3", (1.0, 0.85), 1.5, 0.01,
            hubs=(0.8, 1.25), fit=f"exact-no-shortening:{FRICTION_FIT_MODES}"),
    TrueArm("e'", "as (e), fitted on the start arm's model", (1.0, 0.85), 1.5, 0.01, hubs=(0.8, 1.25), judged=False),
)


def _payload_ref(p) -> float:
    return max(p.payload.mass, 0.1 * p.link2.mass)


def true_parameters(p, spec: dict):
    """The true arm's parameters from start parameters ``p`` and a case's ``spec`` (its TrueArm fields)."""
    from flexcontrol.model.loads import JointFriction

    links = {}
    for k, key in enumerate(("link1", "link2")):
        lk = getattr(p, key)
        links[key] = replace(lk, flexural_rigidity=spec["ei"][k] * lk.flexural_rigidity,
                             damping=(float(spec["damping"]),) * lk.modes)
    out = replace(p, **links, payload=replace(p.payload, mass=spec["payload"] * _payload_ref(p)))
    if spec.get("friction"):
        (b1, c1), (b2, c2) = spec["friction"]
        out = replace(out, joint1=JointFriction(viscous=b1, coulomb=c1), joint2=JointFriction(viscous=b2, coulomb=c2))
    if spec.get("hubs"):
        out = replace(out, hub1=replace(p.hub1, inertia=spec["hubs"][0] * p.hub1.inertia),
                      hub2=replace(p.hub2, inertia=spec["hubs"][1] * p.hub2.inertia))
    return out


def truth_values(p, spec: dict) -> dict:
    """The true value of every unknown of the fit (the keys of ``Identification.estimates``)."""
    t = true_parameters(p, spec)
    out = {"link1.flexural_rigidity": t.link1.flexural_rigidity, "link2.flexural_rigidity": t.link2.flexural_rigidity,
           "payload.mass": t.payload.mass, "damping": float(spec["damping"])}
    if spec.get("friction"):
        for k in ("joint1", "joint2"):
            out[f"{k}.viscous"], out[f"{k}.coulomb"] = getattr(t, k).viscous, getattr(t, k).coulomb
    if spec.get("hubs"):
        out["hub1.inertia"], out["hub2.inertia"] = t.hub1.inertia, t.hub2.inertia
    return out


def true_plant(p, spec: dict):
    """The plant the record is simulated on, or None when it needs the missing finite-element extra."""
    from flexcontrol import Arm, plant_from_spec

    try:
        return plant_from_spec(Arm(true_parameters(p, spec)), spec["plant"])
    except ImportError:
        return None


def measure(plant, exc, seed: int):
    """The record of ``plant`` under excitation ``exc``: joint angles through noisy, quantised encoders."""
    from flexcontrol import simulate
    from flexcontrol.design import measurement_model
    from flexcontrol.identify import JointRecord, held

    view = getattr(plant, "view", plant)
    tr = simulate(plant, np.zeros(view.nq), duration=exc.duration - exc.step, torque=held(exc.t, exc.u), dt=exc.step)
    if not tr.success:
        raise StudyError(f"the record of the true arm failed: {tr.status}: {tr.message}")
    sensor = measurement_model(view, noise_std=(ENCODER_NOISE, ENCODER_NOISE, 0.0, 0.0), seed=int(seed),
                               rate=1.0 / exc.step, encoder_resolution=2 * math.pi / 2 ** ENCODER_BITS)
    theta = np.array([sensor(t, np.r_[q, qd])[:2] for t, q, qd in zip(tr.t, tr.q, tr.qd)])
    return JointRecord(tr.t, theta, tr.u[:len(tr.t)], source="simulated record"), tr


def _design_run(params, model: str, plant, limit) -> dict:
    """The default LQR designed on ``params`` (with ``model``) without their joint friction, run on
    ``plant``: manoeuvre metrics. (A linear design sees Coulomb friction through its slope at rest,
    which is the smoothing of its sign function, ``coulomb / smoothing_velocity``: 3 N m s/rad for
    3 mN m, a damping the arm does not have.)"""
    from flexcontrol import Arm, Manoeuvre, build_controller, simulate
    from flexcontrol.design import manoeuvre_metrics
    from flexcontrol.model.loads import JointFriction

    man = Manoeuvre(start=MOVE[0], target=MOVE[1], duration=MOVE_DURATION, window=MOVE_WINDOW)
    params = replace(params, joint1=JointFriction(), joint2=JointFriction())
    ctrl = build_controller("lqr", Arm(params, model=model), target=man.target, torque_limit=limit)
    view = getattr(plant, "view", plant)
    q0 = np.zeros(view.nq)
    q0[:2] = man.start
    tr = simulate(plant, q0, duration=man.duration, controller=ctrl)
    m = manoeuvre_metrics(view, tr, man)
    keys = ("tip_settling_time_s", "tip_overshoot_pct", "residual_vibration_m", "peak_deflection_m", "steady_offset_m")
    return {"status": tr.status, **{k: m[k] for k in keys}}


def fit_case(case: dict) -> dict:
    """One true arm (a case of :func:`run_cases`): its record, the fit from the start arm, and the
    three LQR designs on its plant. Plain data (JSON)."""
    import time

    from flexcontrol import Arm, ArmParameters
    from flexcontrol.identify import design_excitation, identify
    from flexcontrol.model.parameters import with_modes
    from flexcontrol.studies.setup import TORQUE_LIMIT

    start = Arm(ArmParameters.from_dict(case["start"]), model=case["model"])
    p = start.parameters
    fit_arm = start
    if case.get("fit"):
        kind, n = case["fit"].split(":")
        fit_arm = Arm(with_modes(p, int(n)), model=kind)
    plant = true_plant(p, case)
    if plant is None:
        return {"skipped": "the finite-element extra (pip install 'flexcontrol[fem]') is not installed"}
    began = time.perf_counter()
    exc = design_excitation(start, case["duration"], step=STEP)
    record, _ = measure(plant, exc, case["seed"])
    record_s = time.perf_counter() - began
    fit = identify(record, fit_arm, friction=bool(case.get("friction")), hubs=bool(case.get("hubs")),
                   max_evaluations=case["max_evaluations"])
    truth = true_parameters(p, case)
    limit = tuple(p.limits.torque) if p.limits.torque is not None else TORQUE_LIMIT
    fitted = with_modes(fit.parameters, p.link1.modes)       # the designs all use the start arm's model
    runs = {name: _design_run(q, start.model, plant, limit) for name, q in zip(DESIGNS, (fitted, truth, p))}
    return {"truth": truth_values(p, case), "estimates": fit.estimates, "standard_errors": fit.standard_errors,
            "correlations": fit.correlations, "rms_rad": fit.rms_rad, "success": fit.success, "message": fit.message,
            "evaluations": fit.info["evaluations"], "units": fit.info["units"], "fit_wall_time_s": fit.info["wall_time_s"],
            "record_wall_time_s": record_s, "band_hz": list(exc.band), "parameters": fit.parameters.to_dict(),
            "validation": runs}


# ---------------------------------------------------------------------------------- judging
def tolerance(name: str, spec: dict) -> float | None:
    """Relative tolerance of unknown ``name`` on true arm ``spec``; None where it is not judged
    (damping on the finite-element arm, whose damping is not one modal ratio)."""
    if name == "damping" and spec["plant"].split(":")[0] != CHECKED_PLANT:
        return None
    return TOLERANCES[name.rsplit(".", 1)[-1]]


def checked(spec: dict) -> bool:
    """Whether true arm ``spec``'s estimates and design are checks (its plant is :data:`CHECKED_PLANT`
    and it is not a reported-only twin)."""
    return spec["plant"].split(":")[0] == CHECKED_PLANT and spec.get("judged", True)


def error_rows(spec: dict, res: dict) -> list[dict]:
    """Per unknown: true value, estimate, relative error, standard error, tolerance, within it."""
    rows = []
    for name in sorted(res["truth"], key=lambda n: UNKNOWNS.index(n) if n in UNKNOWNS else len(UNKNOWNS)):
        true, est, se = res["truth"][name], res["estimates"][name], res["standard_errors"][name]
        err = est / true - 1.0
        tol = tolerance(name, spec)
        rows.append({"name": name, "true": true, "estimate": est, "error": err, "se": se, "tolerance": tol,
                     "within": None if tol is None else bool(abs(err) <= tol)})
    return rows


def settle_check(res: dict, design: str = "fitted") -> tuple[bool, str]:
    """Whether ``design``'s LQR settles the tip on the true plant within the tolerance of the true
    arm's design (:data:`SETTLE_TOL`, :data:`SETTLE_FLOOR`), and the detail."""
    v = res["validation"]
    tf, tt = (v[k]["tip_settling_time_s"] for k in (design, "true"))
    tf = math.inf if tf is None else tf
    tt = math.inf if tt is None else tt
    band = max(SETTLE_TOL * tt, SETTLE_FLOOR)
    ok = v[design]["status"] == "success" and math.isfinite(tf) and tf <= tt + band
    return ok, f"{_s(tf)} s against {_s(tt)} s (allowed {_s(tt + band)} s)"


def _s(v) -> str:
    return "never" if v is None or not math.isfinite(v) else f"{v:.3f}"


def _unit(name: str, units: dict) -> str:
    return units.get(name, "") or "-"


def checks_of(specs: list[dict], results: list[dict]) -> list[tuple[str, bool, str]]:
    """``(check, passed, detail)``: every judged estimate of every arm, then each arm's designs."""
    out = []
    for spec, res in zip(specs, results):
        if "skipped" in res or not checked(spec):
            continue
        for r in error_rows(spec, res):
            if r["tolerance"] is not None:
                out.append((f"({spec['key']}) {r['name']} within {100 * r['tolerance']:g} %", r["within"],
                            f"error {100 * r['error']:+.2f} %"))
        ok, detail = settle_check(res)
        out.append((f"({spec['key']}) the fitted arm's LQR settles the tip like the true arm's", ok, detail))
    return out


# ---------------------------------------------------------------------------------- tables
def estimate_table(specs, results) -> dict:
    rows = []
    for spec, res in zip(specs, results):
        if "skipped" in res:
            continue
        for r in error_rows(spec, res):
            rows.append([f"({spec['key']})", r["name"], _unit(r["name"], res["units"]), f"{r['true']:.4g}", f"{r['estimate']:.4g}",
                         f"{100 * r['error']:+.2f}", f"{r['se']:.2g}",
                         "not judged" if r["tolerance"] is None else f"{100 * r['tolerance']:g}",
                         "-" if r["within"] is None else ("yes" if r["within"] else "NO")])
    return {"id": "estimates", "title": "Estimates against the true arms",
            "columns": ["arm", "unknown", "unit", "true", "estimate", "error (%)", "standard error", "tolerance (%)",
                        "within"], "rows": rows,
            "note": "Standard errors from the Jacobian at the solution (white residuals assumed); the errors "
                    "include the fit model's truncation, which they do not."}


def outcome(res: dict) -> str:
    """The optimiser's outcome in a few words: ``converged (ftol)``, ``stopped at the budget`` or its message.

    Examples
    --------
    >>> outcome({"success": True, "message": "`ftol` termination condition is satisfied."})
    'converged (ftol)'
    """
    msg = str(res["message"])
    if res["success"]:
        return f"converged ({msg.split('`')[1]})" if msg.count("`") >= 2 else "converged"
    return "stopped at the budget" if "maximum number of function evaluations" in msg else msg


def cost_table(specs, results) -> dict:
    rows = []
    for spec, res in zip(specs, results):
        if "skipped" in res:
            rows.append([f"({spec['key']})", spec["label"], spec["plant"], f"{spec['duration']:g}", "-", "-", "-", "-",
                         "-", f"not run: {res['skipped']}"])
            continue
        rows.append([f"({spec['key']})", spec["label"], spec["plant"], f"{spec['duration']:g}", res["evaluations"],
                     f"{res['fit_wall_time_s']:.1f}", f"{res['fit_wall_time_s'] / res['evaluations']:.3f}",
                     f"{res['record_wall_time_s']:.1f}", f"{res['rms_rad']:.3g}",
                     outcome(res)])
    return {"id": "fits", "title": "The records and the cost of each fit",
            "columns": ["arm", "true arm", "plant", "record (s)", "simulations", "fit wall time (s)",
                        "per simulation (s)", "record wall time (s)", "RMS residual (rad)", "optimiser"], "rows": rows,
            "note": f"Encoders: white noise of {ENCODER_NOISE:g} rad, then {ENCODER_BITS}-bit counts "
                    f"({2 * math.pi / 2 ** ENCODER_BITS:.3g} rad); wall times of one worker process."}


def validation_table(specs, results) -> dict:
    rows = []
    for spec, res in zip(specs, results):
        if "skipped" in res:
            continue
        for name in DESIGNS:
            v = res["validation"][name]
            rows.append([f"({spec['key']})", name, v["status"], _s(v["tip_settling_time_s"]),
                         f"{v['tip_overshoot_pct']:.2f}", f"{1e6 * v['residual_vibration_m']:.1f}",
                         f"{1e3 * v['peak_deflection_m']:.2f}"])
    (a, b) = MOVE
    return {"id": "validation", "title": f"The default LQR designed on the fitted, true and start arms, run on the true "
                                         f"plant: ({a[0]:g}, {a[1]:g}) to ({b[0]:g}, {b[1]:g}) rad",
            "columns": ["arm", "designed on", "run", "tip settling time (s)", "tip overshoot (%)",
                        "residual vibration (um)", "peak deflection (mm)"], "rows": rows,
            "note": f"Tip settling: within 1 mm of the target and staying; residual vibration: RMS tip motion over "
                    f"the last {MOVE_WINDOW:g} s of {MOVE_DURATION:g} s."}


# ---------------------------------------------------------------------------------- figure
def replay(arm, spec: dict, res: dict):
    """True arm ``spec``'s record again (it is deterministic) and the fit of case result ``res`` as
    an :class:`~flexcontrol.identify.Identification`: ``(record, fit)``."""
    from flexcontrol import ArmParameters
    from flexcontrol.identify import Identification, design_excitation

    exc = design_excitation(arm, spec["duration"], step=STEP)
    record, _ = measure(true_plant(arm.parameters, spec), exc, spec["seed"])
    fit = Identification(ArmParameters.from_dict(res["parameters"]), res["estimates"], res["standard_errors"],
                         {}, res["rms_rad"], res["success"], 0, res["message"])
    return record, fit


def fit_figure(arm, spec: dict, res: dict):
    """Measured, start and fitted joint angles, the residual and its spectrum
    (:func:`flexcontrol.viz.identification_plots.plot_identification`)."""
    from flexcontrol.viz.identification_plots import plot_identification

    record, fit = replay(arm, spec, res)
    return plot_identification(record, fit, arm, title=f"true arm ({spec['key']}): {spec['label']}, on {spec['plant']}")


# ---------------------------------------------------------------------------------- the study
def cases(arm, quick: bool) -> list[dict]:
    """The fit cases: one per true arm (the quick variant: the first), the start arm in each."""
    from dataclasses import asdict

    i = 0 if quick else 1
    arms = TRUE_ARMS[:1] if quick else TRUE_ARMS
    # longest first, so that the pool's workers finish together
    order = sorted(range(len(arms)), key=lambda k: (arms[k].friction is None, arms[k].plant == PLANT))
    return [{**asdict(arms[k]), "duration": RECORD[i], "max_evaluations": FRICTION_EVALUATIONS if arms[k].friction else MAX_EVALUATIONS[i],
             "seed": SEED + k, "start": arm.parameters.to_dict(), "model": arm.model} for k in order]


def _largest(specs, results, kind: str) -> tuple[float, str]:
    """The largest |error| (%) over the exact-plant arms of unknowns whose name ends in ``kind``, and where."""
    best = (0.0, "-")
    for spec, res in zip(specs, results):
        if "skipped" in res or not checked(spec):
            continue
        for r in error_rows(spec, res):
            if r["name"].endswith(kind) and abs(100 * r["error"]) >= best[0]:
                best = (abs(100 * r["error"]), f"({spec['key']}) {r['name']}")
    return best


def _span(values, fmt: str) -> str:
    lo, hi = fmt.format(min(values)), fmt.format(max(values))
    return lo if lo == hi else f"{lo} to {hi}"


def _lqr_text(spec: dict, res: dict) -> str:
    v = res["validation"]
    t = {k: _s(v[k]["tip_settling_time_s"]) for k in DESIGNS}
    o = {k: f"{v[k]['tip_overshoot_pct']:.2f}" for k in DESIGNS}
    return (f"({spec['key']}) On the true plant the LQR from the fitted arm settles the tip in {t['fitted']} s with "
            f"{o['fitted']} % overshoot; from the true parameters {t['true']} s and {o['true']} %; from the start arm "
            f"{t['start']} s and {o['start']} %.")


def strongest_correlation(res: dict, name: str) -> tuple[str, float] | None:
    """The unknown whose estimate correlates most with ``name``'s in fit ``res``, and the coefficient."""
    c = res.get("correlations") or {}
    names, M = c.get("names", []), np.array(c.get("matrix", []), dtype=float)
    if name not in names or M.shape != (len(names), len(names)):
        return None
    i = names.index(name)
    row = np.where(np.arange(len(names)) == i, 0.0, np.nan_to_num(np.abs(M[i])))
    j = int(np.argmax(row))
    return names[j], float(M[i, j])


def _correlation_text(specs, results) -> str:
    """For every estimate outside its tolerance, its strongest correlation (a near-trade-off)."""
    parts = []
    for spec, res in zip(specs, results):
        for r in ([] if "skipped" in res else error_rows(spec, res)):
            pair = strongest_correlation(res, r["name"]) if r["within"] is False else None
            if pair is not None:
                parts.append(f"({spec['key']}) {r['name']} with {pair[0]} {pair[1]:+.2f}")
    return ("Strongest correlation of each estimate outside its tolerance (from the fit's covariance): "
            + "; ".join(parts) + ".") if parts else ""


def _lqr_finding(done) -> str:
    """How far the designs from the fitted and from the start arm are from the true arm's, over all arms."""
    def gap(name, key):
        d = [abs(r["validation"][name][key] - r["validation"]["true"][key]) for _, r in done
             if r["validation"][name][key] is not None and r["validation"]["true"][key] is not None]
        return max(d) if d else math.nan
    st, ov = "tip_settling_time_s", "tip_overshoot_pct"
    start_ok = [settle_check(r, "start")[0] for s, r in done if checked(s)]
    return (f"On the true plants the LQR designed on the fitted arm settles the tip within {gap('fitted', st):.3f} s of "
            f"the one designed on the true parameters, its overshoot within {gap('fitted', ov):.2f} points; the one "
            f"designed on the start arm differs by up to {gap('start', st):.3f} s and {gap('start', ov):.2f} points"
            + (f", and would pass the settling check too on {sum(start_ok)} of {len(start_ok)} checked arms: the "
               "default LQR tolerates these changes of the arm" if any(start_ok) else ""))


def _texts(arm, specs, results, checks, quick: bool) -> tuple[str, list]:
    """The summary and the findings, from the results."""
    done = [(s, r) for s, r in zip(specs, results) if "skipped" not in r]
    failed = [c for c in checks if not c[1]]
    lead = ("Failed checks: " + "; ".join(f"{c}: {d}" for c, _, d in failed) + ".") if failed else ""
    outside = [f"({s['key']}) {r['name']} {100 * r['error']:+.2f} % (tolerance {100 * r['tolerance']:g} %)"
               for s, res in done if not checked(s) for r in error_rows(s, res) if r["within"] is False]
    if outside:
        lead = (lead + " " if lead else "") + ("Outside the tolerances on the arms reported but not checked: "
                                               + "; ".join(outside) + ".")
    arms = "; ".join(f"({s['key']}) {s['label']} on {s['plant']}" for s in specs)
    q = 2 * math.pi / 2 ** ENCODER_BITS
    setup = (f"{'The quick variant fits one true arm' if quick else f'{len(specs)} true arms'}: {arms}. Each record is "
             f"{specs[0]['duration']:g} s of the multisine of design_excitation sized on the start arm, sampled at "
             f"{1 / STEP:g} Hz, read through encoders with white noise of {ENCODER_NOISE:g} rad and {ENCODER_BITS}-bit "
             f"counts ({q:.3g} rad); the fit starts from the study's arm and uses its model (arm (c): the exact model without shortening, {FRICTION_FIT_MODES} modes per link, from the same numbers; see the findings).")
    kinds = [("flexural_rigidity", "EI"), ("mass", "payload"), ("damping", "damping"), ("viscous", "viscous friction"),
             ("coulomb", "Coulomb friction"), ("inertia", "hub inertia")]
    worst = [(lab, *_largest(specs, results, k), TOLERANCES[k]) for k, lab in kinds]
    acc = "Largest errors on the exact-plant arms: " + "; ".join(
        f"{lab} {e:.2f} % at {where} (tolerance {100 * tol:g} %)" for lab, e, where, tol in worst if where != "-") + "."
    sims = [r["evaluations"] for _, r in done]
    walls = [r["fit_wall_time_s"] for _, r in done]
    per = [r["fit_wall_time_s"] / r["evaluations"] for _, r in done]
    cost = (f"The fits took {_span(sims, '{:d}')} simulations and {_span(walls, '{:.1f}')} s, "
            f"{_span(per, '{:.3f}')} s per simulation ({sum(walls):.0f} s of worker time in all; the record, "
            "simulated on the true plant, is timed apart)." if done else "")
    stopped = [f"({s['key']}) after {r['evaluations']}" for s, r in done if not r["success"]]
    conv = [f"{r['rms_rad']:.2g}" for _, r in done if r["success"]]
    if stopped:
        cost += (" Stopped at the budget, not converged: " + ", ".join(stopped) + " simulations; their RMS residuals "
                 "are " + ", ".join(f"{r['rms_rad']:.2g}" for _, r in done if not r["success"]) + " rad"
                 + (f" against {', '.join(conv)} rad of the converged fits." if conv else "."))
    lqr = " ".join(_lqr_text(s, r) for s, r in done)
    ap = arm.parameters
    why = (f"Tolerances: EI {100 * TOLERANCES['flexural_rigidity']:g} %, payload {100 * TOLERANCES['mass']:g} %, "
           f"damping {100 * TOLERANCES['damping']:g} %, friction {100 * TOLERANCES['viscous']:g} %, hub inertia "
           f"{100 * TOLERANCES['inertia']:g} %. The start arm's model ({arm.model}, {ap.link1.modes} + {ap.link2.modes} "
           "modes) is not the plant, so its estimates carry its error as well as the noise's; the standard errors measure "
           "only the latter, and the errors are larger than them. Damping and friction dissipate little energy over a "
           "record and are the first to absorb model error; with friction or hub inertias among the unknowns it shifts "
           f"EI2 and the payload, so arms (c) and (e) are fitted on exact-no-shortening:{FRICTION_FIT_MODES} and their "
           "twins (c') and (e') on the start arm's model are reported, not checked.")
    if any(s["plant"].split(":")[0] != CHECKED_PLANT for s in specs):
        why += (" The finite-element arm's damping is proportional to stiffness (a higher mode is damped more), which "
                "one modal ratio cannot represent: its estimates are reported against the tolerances, not checked, "
                "and its damping ratio is not judged.")
    skipped = " ".join(f"({s['key']}) not run: {r['skipped']}." for s, r in zip(specs, results) if "skipped" in r)
    corr = _correlation_text(specs, results)
    summary = "\n\n".join(p for p in (lead, setup, acc, corr, cost, lqr, why, skipped) if p)
    findings = [{"text": acc.rstrip("."), "refs": ["estimates"], "headline": True}]
    if done:
        findings.append({"text": cost.rstrip("."), "refs": ["fits"]})
        findings.append({"text": _lqr_finding(done), "refs": ["validation"], "headline": True})
        s0, r0 = done[0]
        passed = math.sqrt(ENCODER_NOISE ** 2 + q ** 2 / 12) * math.sqrt(2 * r0["band_hz"][1] * STEP)
        findings.append({"text": f"On true arm ({s0['key']}) the fitted arm's joint angles follow the measured ones "
                                 f"to {r0['rms_rad']:.3g} rad RMS after the fit's low-pass at {r0['band_hz'][1]:.3g} Hz, "
                                 f"of which the encoder noise and quantisation passed by it are about {passed:.2g} rad: "
                                 "the rest is the fit model's truncation, largest near the top of the band",
                         "refs": ["fit", "fits"]})
    return summary, findings


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Fit every true arm (cases on the pool), judge the estimates and the designs, draw one fit."""
    out_dir = Path(out_dir)
    specs = cases(arm, quick)
    results = run_cases(specs, fit_case, out_dir=out_dir / "cases", progress=progress, label="fits")
    order = sorted(range(len(specs)), key=lambda k: specs[k]["key"])
    specs, results = [specs[k] for k in order], [results[k] for k in order]
    checks = checks_of(specs, results)
    tables = [estimate_table(specs, results), cost_table(specs, results), validation_table(specs, results)]
    tables.append({"id": "checks", "title": "Checks of the identification study", "columns": ["check", "passed", "detail"],
                   "rows": [[c, "yes" if p else "NO", d] for c, p, d in checks]})
    data = [save_table_csv(t, out_dir / f"{t['id']}.csv") for t in tables[:3]]
    spec, res = specs[0], results[0]
    figures = []
    if "skipped" not in res:
        figures = list(save_figure_pair(fit_figure(arm, spec, res), out_dir, "fit"))
    summary, findings = _texts(arm, specs, results, checks, quick)
    ok = all(c[1] for c in checks) and bool(checks)
    metrics = {}
    for s, r in zip(specs, results):
        if "skipped" in r:
            continue
        metrics[f"arm_{s['key']}_simulations"] = r["evaluations"]
        metrics[f"arm_{s['key']}_fit_wall_time_s"] = r["fit_wall_time_s"]
        for e in error_rows(s, r):
            metrics[f"arm_{s['key']}_{e['name'].replace('.', '_')}_error_pct"] = 100 * e["error"]
    captions = {"fit": f"True arm ({spec['key']}): measured joint angles against those of the start and the fitted arm "
                       "under the recorded torques (top), the residual measured - fitted (middle) and its power "
                       "spectral density with the fitted arm's free-joint modes dotted (bottom)."}
    return StudyResult(name=NAME, title=TITLE, summary=summary, figures=figures, tables=tables, metrics=metrics,
                       success=ok, status="success" if ok else "check-failed",
                       message="all checks passed" if ok else "; ".join(c for c, p, _ in checks if not p),
                       seeds={"encoder_noise": SEED}, data=data, captions=captions, findings=findings)


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
