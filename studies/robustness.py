"""Robustness: the controllers of the comparison study on plants that differ from their design model.

Every controller of :mod:`~flexcontrol.studies.builtin.controller_comparison` (same designs, gains,
horizons, rates, manoeuvre and simulator) is designed once, on the nominal arm, and then run
unchanged on perturbed plants:

* payload mass 0 to 0.5 kg (the payload's rotary inertia scales with its mass: same body shape);
* flexural rigidity EI of both links scaled by 0.8 to 1.2;
* unmodelled dynamics: a plant with one more assumed mode per link than the design model (3 + 3
  for the benchmark arm).

The state-feedback controllers (and the MPC controllers, which take the state) see the plant
state through :class:`DesignStateView`, ``x_design = S x_plant`` (:func:`design_state_map`): the
joint angles, and each link's deflection field expressed in the design model's modes by the
kinetic-energy projection the design modes are orthonormal in. For the plant with more modes
the tip loads are unchanged, the design modes are exactly the plant's first two modes of each
link and orthogonal to the third, so the view takes the first two modes of each link (and their
rates) and drops the third: the extra mode acts on the plant but is invisible to the feedback.
A payload or EI change alters the mode shapes themselves (link 2's second mode changes the sign
of its tip value between 0.1 and 0.5 kg of payload), so the plant's modal amplitudes are
projected rather than passed on as if they were the design model's. The LQG controller reads
the plant's own encoders and root strain gauges (the curvature includes every plant mode:
observation spillover).

Further perturbations:

* sensor noise of the LQG controller: 0 to 100 times the noise it was designed for (its Kalman
  filter is not retuned);
* torque limits of the simulator scaled by 0.25 to 1.5; the MPC problems keep the nominal limits
  as constraints (designed once).

Each perturbation x controller is one case of :func:`~flexcontrol.studies.framework.run_cases`, stored as
its own file: the sweep resumes and runs on the local process pool or on Dask. A case records an
outcome instead of failing: ``settled`` (inside the 2 % band before the end), ``converging``
(final joint error below the comparison study's pass threshold, not yet settled), ``not
converging``, ``growing`` (the tip error in the last window exceeds ``GROWTH`` times that of the
window before), ``saturated`` (a torque still at its limit in the last window: an oscillation
held bounded by the saturation, typically a sampled-data instability of the linear loop),
``diverged`` (the simulation stopped: deflection limit, non-finite state, or the integrator's
step size collapsing where large deflections take the model out of its validity region) or
``error`` (the controller raised). The first two count as stable. Each case also gives the
spectral radius of the sampled linear closed loop (nominal controller, perturbed plant, at the
target) for the controllers with a linear law; the MPC controllers have none.

The nominal case of every controller is, bit for bit, the run of the comparison study.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path

import numpy as np

from flexcontrol.viz.plotting import pyplot
from flexcontrol.studies.framework import StudyResult, run_cases, save_figure_pair, save_table_csv
from flexcontrol.studies import setup as cc

NAME = "robustness"
TITLE = "Robustness of the controllers to plant perturbations"

#: Controllers, as in the comparison study (designed once on the nominal arm).
CONTROLLERS = cc.CONTROLLERS
#: Perturbation values: (quick, full). Payload in kg, the others as factors of the nominal value.
PAYLOAD_KG = ((0.0, 0.5), (0.0, 0.05, 0.2, 0.3, 0.4, 0.5))
EI_SCALE = ((0.8,), (0.8, 0.9, 1.1, 1.2))
NOISE_SCALE = ((10.0,), (0.0, 3.0, 10.0, 30.0, 100.0))
TORQUE_SCALE = ((0.5,), (0.25, 0.5, 0.75, 1.5))
#: Assumed modes added to each link of the plant in the unmodelled-dynamics case.
EXTRA_MODES = 1
#: Growth factor of the tip error between the last two windows that marks a growing oscillation,
#: and the smallest tip error (m) it applies to (below it the arm is at rest to display accuracy).
GROWTH = 1.5
GROWTH_FLOOR_M = 1e-3
#: Outcomes that count as stable.
STABLE = ("settled", "converging")

#: Perturbation families: key, axis label, unit factor for plots.
FAMILIES = {
    "payload": ("payload mass (kg)", "payload_kg"),
    "stiffness": ("EI / nominal EI", "ei_scale"),
    "modes": ("assumed modes per link in the plant", "extra_modes"),
    "noise": ("LQG sensor noise / design noise", "noise_scale"),
    "torque": ("torque limit / nominal limit", "torque_scale"),
}


# ---------------------------------------------------------------------------------- plant
def design_state_map(design, plant) -> np.ndarray:
    """The linear map ``x_design = S x_plant`` of the design model's view of the plant state.

    The joint angles pass unchanged; each link's deflection field ``w(x) = phi_plant(x) delta``
    is expressed in the design model's modes by the projection of its kinetic-energy inner
    product (with the design model's tip loads), the inner product the design modes are
    orthonormal in. Rates map alike. With the same tip loads (a plant with more modes), the
    design modes are the plant's first modes and are orthogonal to the others, so ``S`` is the
    truncation to the first modes of each link (to round-off).

    Parameters
    ----------
    design, plant : Arm
        The design model and the plant (same link lengths and densities).

    Returns
    -------
    ndarray, shape (2 design.nq, 2 plant.nq)

    Examples
    --------
    >>> import dataclasses, numpy as np
    >>> from flexcontrol import Arm
    >>> arm = Arm.from_preset()
    >>> plant = Arm(plant_parameters(arm.parameters, extra_modes=1))
    >>> S = design_state_map(arm, plant)
    >>> S.shape, bool(np.allclose(S, np.eye(16)[[0, 1, 2, 3, 5, 6, 8, 9, 10, 11, 13, 14]], atol=1e-9))
    ((12, 16), True)
    """
    from flexcontrol.model.modes import quadrature

    nd, npl = design.nq, plant.nq
    T = np.zeros((nd, npl))
    T[0, 0] = T[1, 1] = 1.0
    rd, rp = 2, 2
    for md, mp in zip(design.modes, plant.modes):
        if not (math.isclose(md.length, mp.length) and math.isclose(md.density, mp.density)):
            raise ValueError("the plant's links must have the design model's lengths and densities")
        xs, ws = quadrature(md.length)
        pd, pp = md.shape(xs), mp.shape(xs)
        cross = md.density * (pd * ws) @ pp.T
        cross += md.tip_mass * np.outer(md.phi_e, mp.phi_e) + md.tip_inertia * np.outer(md.dphi_e, mp.dphi_e)
        T[rd:rd + md.n, rp:rp + mp.n] = np.linalg.solve(md.gram(), cross)
        rd, rp = rd + md.n, rp + mp.n
    S = np.zeros((2 * nd, 2 * npl))
    S[:nd, :npl] = S[nd:, npl:] = T
    return S


class DesignStateView:
    """Run a controller designed on another model of the arm on the plant.

    ``u = controller(t, S y)``: the controller sees the plant state through
    :func:`design_state_map` (joint angles, and each link's deflection expressed in the design
    model's modes), and nothing the design model cannot represent.

    Examples
    --------
    >>> import numpy as np
    >>> view = DesignStateView(lambda t, y: y[:2].copy(), np.eye(12, 16))
    >>> view(0.0, np.arange(16.0)).tolist()
    [0.0, 1.0]
    """

    def __init__(self, controller, S):
        self.controller = controller
        self.S = np.asarray(S, dtype=float)

    def reset(self) -> None:
        if hasattr(self.controller, "reset"):
            self.controller.reset()

    def __call__(self, t: float, y) -> np.ndarray:
        return self.controller(t, self.S @ np.asarray(y, dtype=float))


def embed_state_feedback(controller, S):
    """The :class:`~flexcontrol.sim.feedback.LinearStateFeedback` equal to ``DesignStateView(controller, S)``.

    ``u = u_ff - K (S x - x_ref) = u_ff - K S (x - x_ref_p)`` with ``S x_ref_p = x_ref`` (the
    reference has no deflection, so ``x_ref_p`` holds the joint angles); it runs in the
    simulator's compiled loop.
    """
    from flexcontrol import LinearStateFeedback

    xr = np.linalg.lstsq(S, controller.x_ref, rcond=None)[0]
    if not np.allclose(S @ xr, controller.x_ref, rtol=0.0, atol=1e-12):
        raise ValueError("the reference state is not representable in the plant's coordinates")
    return LinearStateFeedback(controller.gain @ S, x_ref=xr, u_ff=controller.u_ff)


def plant_parameters(params, *, payload_kg=None, ei_scale: float = 1.0, extra_modes: int = 0):
    """Parameters of a perturbed plant (the nominal ones with the given changes).

    Examples
    --------
    >>> from flexcontrol import ArmParameters
    >>> p = plant_parameters(ArmParameters.from_preset(), payload_kg=0.5, ei_scale=0.8, extra_modes=1)
    >>> p.payload.mass, p.n_modes
    (0.5, (3, 3))
    """
    p = params
    if payload_kg is not None:
        m0 = p.payload.mass
        inertia = p.payload.inertia * payload_kg / m0 if m0 > 0 else p.payload.inertia
        p = dataclasses.replace(p, payload=dataclasses.replace(p.payload, mass=float(payload_kg), inertia=inertia))
    links = []
    for lk in p.links:
        changes = {}
        if ei_scale != 1.0:
            changes["flexural_rigidity"] = lk.flexural_rigidity * float(ei_scale)
        if extra_modes:
            changes.update(modes=lk.modes + int(extra_modes), damping=())
        links.append(dataclasses.replace(lk, **changes) if changes else lk)
    return dataclasses.replace(p, link1=links[0], link2=links[1])


# ---------------------------------------------------------------------------------- cases
NOMINAL = {"payload_kg": None, "ei_scale": 1.0, "extra_modes": 0, "noise_scale": 1.0, "torque_scale": 1.0}


def perturbations(arm, quick: bool) -> list[tuple[str, float, dict]]:
    """``(family, value, plant)`` of every perturbed plant, the nominal one first (family ``nominal``)."""
    i = 0 if quick else 1
    out = [("nominal", 0.0, dict(NOMINAL))]
    out += [("payload", float(m), dict(NOMINAL, payload_kg=float(m))) for m in PAYLOAD_KG[i]
            if not math.isclose(m, arm.parameters.payload.mass)]
    out += [("stiffness", float(s), dict(NOMINAL, ei_scale=float(s))) for s in EI_SCALE[i]]
    out += [("modes", float(EXTRA_MODES), dict(NOMINAL, extra_modes=EXTRA_MODES))]
    out += [("noise", float(s), dict(NOMINAL, noise_scale=float(s))) for s in NOISE_SCALE[i]]
    out += [("torque", float(s), dict(NOMINAL, torque_scale=float(s))) for s in TORQUE_SCALE[i]]
    return out


def family_value(arm, family: str, plant: dict) -> float:
    """The x-axis value of a plant in a family's plot (the nominal plant belongs to every family)."""
    if family == "payload":
        return arm.parameters.payload.mass if plant["payload_kg"] is None else plant["payload_kg"]
    if family == "modes":
        return float(arm.parameters.link1.modes + plant["extra_modes"])
    return float(plant[FAMILIES[family][1]])


def make_cases(arm, quick: bool) -> list[dict]:
    """The sweep's cases: every plant with every controller (noise: LQG only)."""
    i = 0 if quick else 1
    params = arm.parameters.to_dict()
    cases = []
    for family, value, plant in perturbations(arm, quick):
        for name in CONTROLLERS:
            if family == "noise" and name != "LQG":
                continue
            cases.append({"controller": name, "family": family, "value": value, "plant": plant, "arm": params,
                          "quick": bool(quick), "duration": cc.DURATION[i], "window": cc.WINDOW[i]})
    return cases


@functools.lru_cache(maxsize=None)
def _nominal(params_json: str):
    from flexcontrol import Arm
    from flexcontrol import ArmParameters

    return Arm(ArmParameters.from_dict(json.loads(params_json)))


@functools.lru_cache(maxsize=None)
def _design(params_json: str, quick: bool, name: str) -> dict:
    """The comparison study's design of ``name`` on the nominal arm; made once per process."""
    return cc.build_controllers(_nominal(params_json), quick, (name,))[name]


def linear_spectral_radius(nominal, plant, name: str, spec: dict) -> float | None:
    """Largest |z| of the sampled linear loop (nominal controller, plant linearised at the target).

    None for the MPC controllers (no linear law).
    """
    from flexcontrol.linear import linearize_matrices

    ctrl = spec["controller"]
    if name in ("linear MPC", "NMPC-RTI"):
        return None
    lm = linearize_matrices(plant, cc.TARGET, dt=1.0 / cc.SIM_RATE, outputs=("joints", "curvature"))
    A, B, C = lm.A, lm.B, lm.C
    E = design_state_map(nominal, plant)
    if name == "LQG":
        K, M, Ad, Bd, Cd = ctrl.K, ctrl.M, ctrl.Ad, ctrl.Bd, ctrl.C
        F = Ad - Bd @ K
        I = np.eye(Ad.shape[0])
        Acl = np.block([[A - B @ K @ M @ C, -B @ K @ (I - M @ Cd)],
                        [F @ M @ C, F @ (I - M @ Cd)]])
    else:
        K = ctrl.gain_at(cc.TARGET[1]) if name == "scheduled LQR" else ctrl.gain
        Acl = A - B @ K @ E
    return float(np.max(np.abs(np.linalg.eigvals(Acl))))


def classify(sim_success: bool, final_ok: bool, settled: bool, growing: bool, saturated: bool = False) -> str:
    """Outcome of a run (see the module docstring).

    Examples
    --------
    >>> classify(True, True, False, False), classify(False, False, False, False)
    ('converging', 'diverged')
    """
    if not sim_success:
        return "diverged"
    if growing:
        return "growing"
    if saturated:
        return "saturated"
    if not final_ok:
        return "not converging"
    return "settled" if settled else "converging"


def evaluate_case(case: dict) -> dict:
    """Run one controller on one perturbed plant; outcome, metrics and the linear check.

    An unstable run is a result (``outcome``), not an error.
    """
    from flexcontrol.design import DEFAULT_NOISE, measurement_model
    from flexcontrol.errors import FlexcontrolError
    from flexcontrol.design import Manoeuvre, manoeuvre_metrics
    from flexcontrol import Arm
    from flexcontrol import simulate

    name, plant_case = case["controller"], case["plant"]
    i = 0 if case["quick"] else 1
    pj = json.dumps(case["arm"], sort_keys=True)
    nominal = _nominal(pj)
    spec = _design(pj, bool(case["quick"]), name)
    plant = Arm(plant_parameters(nominal.parameters, payload_kg=plant_case["payload_kg"],
                                 ei_scale=plant_case["ei_scale"], extra_modes=plant_case["extra_modes"]))
    limit = tuple(plant_case["torque_scale"] * u for u in cc.TORQUE_LIMIT)
    man = Manoeuvre(start=cc.START, target=cc.TARGET, duration=case["duration"], kind="joint", window=case["window"])
    controller, sensor = spec["controller"], None
    if spec["sensor"] is not None:  # LQG: the plant's own encoders and strain gauges
        sensor = measurement_model(plant, noise_std=tuple(plant_case["noise_scale"] * s for s in DEFAULT_NOISE),
                                   seed=cc.SEED)
    elif plant.parameters != nominal.parameters:
        S = design_state_map(nominal, plant)
        if hasattr(controller, "gain") and hasattr(controller, "u_ff"):
            controller = embed_state_feedback(controller, S)
        else:
            controller = DesignStateView(controller, S)
    result = {"design_stable": spec["stable"], "torque_limit_nm": list(limit)}
    try:
        result["linear_spectral_radius"] = linear_spectral_radius(nominal, plant, name, spec)
    except (FlexcontrolError, ValueError, np.linalg.LinAlgError) as err:
        result["linear_spectral_radius"] = None
        result["linear_message"] = f"{type(err).__name__}: {err}"
    q0 = np.zeros(plant.nq)
    q0[:2] = man.start
    try:
        tr = simulate(plant, q0, duration=man.duration, controller=controller, rate=cc.SIM_RATE, sensor=sensor,
                      torque_limit=limit)
    except (FlexcontrolError, ArithmeticError, ValueError, RuntimeError, np.linalg.LinAlgError) as err:
        return result | {"outcome": "error", "stable": False, "sim_status": "error",
                         "message": f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}",
                         "metrics": {}, "simulated_s": 0.0}
    m = manoeuvre_metrics(plant, tr, man)
    m = {k: v for k, v in m.items() if k not in ("step_time_s", "controller_time_s")}  # wall times
    move = float(np.max(np.abs(np.subtract(man.target, man.start))))
    final_ok = bool(m["final_joint_error_rad"] < cc.FINAL_FRACTION[i] * move)
    q_t = np.zeros(plant.nq)
    q_t[:2] = man.target
    err = np.linalg.norm(tr.tip - plant.tip_position(q_t), axis=1)
    t_end = float(tr.t[-1])
    last = err[tr.t >= t_end - man.window]
    prev = err[(tr.t >= t_end - 2 * man.window) & (tr.t < t_end - man.window)]
    growing = bool(len(prev) and last.max() > GROWTH_FLOOR_M and last.max() > GROWTH * prev.max())
    settled = math.isfinite(m["settling_time_s"])
    u_last = np.max(np.abs(tr.u[tr.t >= t_end - man.window]), axis=0)
    saturated = bool(np.any(u_last >= (1.0 - 1e-9) * np.asarray(limit)))
    outcome = classify(tr.success, final_ok, settled, growing, saturated)
    w = np.abs(plant.tip_deflections(tr.q))
    m["peak_tip_deflection_ratio"] = float(np.max(w / np.asarray(plant.lengths)))
    return result | {"outcome": outcome, "stable": outcome in STABLE, "sim_status": tr.status, "message": tr.message,
                     "metrics": m, "simulated_s": t_end, "final_ok": final_ok, "growing": growing, "saturated": saturated,
                     "max_abs_u": np.max(np.abs(tr.u), axis=0)}


# ---------------------------------------------------------------------------------- output

def _num(v) -> float:
    return math.nan if v is None else float(v)


PANELS = (("tip_rms_error_m", 1e3, "tip RMS error (mm)"), ("residual_vibration_m", 1e3, "residual vibration (mm)"),
          ("settling_time_s", 1.0, "settling time (s)"), ("peak_torque", 1.0, "peak torque (N m)"))


def robustness_figure(arm, families: dict[str, list[dict]]):
    """Metrics vs perturbation, one row per family and one line per controller; x: not stable.

    ``families`` maps a family to its points (rows of the sweep with the x value ``x``).
    """
    from flexcontrol.viz.plotting import color_for

    plt = pyplot()
    fams = [f for f in FAMILIES if families.get(f)]
    fig, axs = plt.subplots(len(fams), 4, figsize=(15, 2.6 * len(fams) + 0.6), squeeze=False)
    fig.subplots_adjust(left=0.07, right=0.86, top=0.94, bottom=0.05, hspace=0.55, wspace=0.3)
    for row, family in zip(axs, fams):
        rows = families[family]
        for name in [n for n in CONTROLLERS if any(r["controller"] == n for r in rows)]:
            rs = sorted((r for r in rows if r["controller"] == name), key=lambda r: r["x"])
            x = np.array([r["x"] for r in rs])
            bad = np.array([not r["result"]["stable"] for r in rs])
            ms = [r["result"].get("metrics", {}) for r in rs]
            for ax, (key, scale, _label) in zip(row, PANELS):
                for j, ls in (((1, "-"), (2, "--")) if key == "peak_torque" else ((0, "-"),)):
                    k = f"peak_torque{j}_nm" if key == "peak_torque" else key
                    y = scale * np.array([_num(m.get(k)) for m in ms])
                    ax.plot(x, y, ls, marker="o", ms=3, color=color_for(name), lw=1.0,
                            label=name if j <= 1 else None)
                    ax.plot(x[bad], y[bad], "x", color=color_for(name), ms=8, mew=1.8)
        for ax, (key, _s, label) in zip(row, PANELS):
            ax.set_ylabel(label, fontsize=8)
            ax.set_xlabel(FAMILIES[family][0], fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
            ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    handles = {}
    for ax in axs.flat:
        for h, lb in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lb, h)
    fig.legend(list(handles.values()), list(handles.keys()), loc="upper left", bbox_to_anchor=(0.87, 0.94), fontsize=8)
    fig.suptitle("Metrics vs perturbation (x: not stable; settling-time gaps: not settled; "
                 "peak torque solid: joint 1, dashed: joint 2)", fontsize=10)
    return fig


def _label(family: str, arm, plant: dict) -> str:
    if family == "nominal":
        return "nominal"
    v = family_value(arm, family, plant)
    return {"payload": f"payload {v:g} kg", "stiffness": f"EI x {v:g}", "modes": f"{v:g} + {v:g} plant modes",
            "noise": f"LQG noise x {v:g}", "torque": f"torque limit x {v:g}"}[family]


def _g(v, fmt="{:.4g}"):
    return "-" if v is None else fmt.format(v)


def _short(result: dict) -> str:
    o = result["outcome"]
    if o == "diverged":
        return f"diverged ({result['sim_status']})"
    return o


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Run the sweep of perturbed plants x controllers; write tables, figures and data to ``out_dir``."""
    out_dir = Path(out_dir)
    cases = make_cases(arm, quick)
    results = run_cases(cases, evaluate_case, out_dir=out_dir / "cases", progress=progress, label="plant x controller")
    rows = []
    for c, r in zip(cases, results):
        rows.append({"controller": c["controller"], "family": c["family"], "plant": c["plant"], "result": r,
                     "label": _label(c["family"], arm, c["plant"])})
    errors = [r for r in rows if r["result"]["outcome"] == "error"]

    # long table: every case
    long = {"title": "Every case: perturbed plant x controller (designs of the nominal arm)",
            "columns": ["plant", "controller", "outcome", "tip RMS error (mm)", "residual vibration (mm)",
                        "settling time (s)", "peak tau1 (N m)", "peak tau2 (N m)", "final joint error (rad)",
                        "linear |z|max"], "rows": []}
    for r in rows:
        res, m = r["result"], r["result"].get("metrics", {})
        long["rows"].append([r["label"], r["controller"], _short(res),
                             _g(None if m.get("tip_rms_error_m") is None else 1e3 * m["tip_rms_error_m"]),
                             _g(None if m.get("residual_vibration_m") is None else 1e3 * m["residual_vibration_m"]),
                             "not settled" if m and m.get("settling_time_s") is None else _g(m.get("settling_time_s")),
                             _g(m.get("peak_torque1_nm"), "{:.3g}"), _g(m.get("peak_torque2_nm"), "{:.3g}"),
                             _g(m.get("final_joint_error_rad"), "{:.2e}"),
                             _g(res.get("linear_spectral_radius"), "{:.6f}")])
    # stability matrix: plants x controllers
    labels = list(dict.fromkeys(r["label"] for r in rows))
    grid = {(r["label"], r["controller"]): _short(r["result"]) for r in rows}
    matrix = {"title": "Outcome per plant and controller (stable: settled or converging)",
              "columns": ["plant", *CONTROLLERS],
              "rows": [[lb, *[grid.get((lb, n), "") for n in CONTROLLERS]] for lb in labels]}
    data = [save_table_csv(long, out_dir / "cases.csv"), save_table_csv(matrix, out_dir / "outcomes.csv")]

    nominal_rows = [r for r in rows if r["family"] == "nominal"]
    families = {}
    for family in FAMILIES:
        fam = [r for r in rows if r["family"] == family]
        names = {r["controller"] for r in fam}
        pts = [dict(r, x=family_value(arm, family, r["plant"])) for r in fam]
        pts += [dict(r, x=family_value(arm, family, NOMINAL)) for r in nominal_rows if r["controller"] in names]
        families[family] = pts
    figures = list(save_figure_pair(robustness_figure(arm, families), out_dir, "robustness"))

    # summary per controller
    metrics: dict = {"cases": len(rows), "cases_stable": sum(r["result"]["stable"] for r in rows),
                     "cases_error": len(errors), "duration_s": cases[0]["duration"]}
    per = []
    for name in CONTROLLERS:
        rs = [r for r in rows if r["controller"] == name]
        unstable = [r for r in rs if not r["result"]["stable"]]
        metrics[f"{cc.slug(name)}_stable_cases"] = len(rs) - len(unstable)
        metrics[f"{cc.slug(name)}_cases"] = len(rs)
        if unstable:
            per.append(f"{name}: stable in {len(rs) - len(unstable)} of {len(rs)} plants; not on "
                       + "; ".join(f"{r['label']} ({_short(r['result'])})" for r in unstable) + ".")
        else:
            per.append(f"{name}: stable on all {len(rs)} plants.")
    nominal_ok = all(r["result"]["stable"] for r in nominal_rows)
    nominal_failed = [r["controller"] for r in nominal_rows if not r["result"]["stable"]]
    i = 0 if quick else 1
    summary = "\n\n".join([
        f"The {len(CONTROLLERS)} controllers of the comparison study, designed once on the nominal arm, run the "
        f"same manoeuvre (theta = {cc.START} to {cc.TARGET} rad, {cases[0]['duration']:g} s, torques saturated at "
        f"{cc.TORQUE_LIMIT} N m unless scaled) on {len(labels)} plants: payload {min(PAYLOAD_KG[i]):g} to "
        f"{max(PAYLOAD_KG[i]):g} kg, EI x {min(EI_SCALE[i]):g} to {max(EI_SCALE[i]):g}, one more mode per link than "
        f"the design model (the controllers see the design model's part of the state), LQG sensor noise up to "
        f"{max(NOISE_SCALE[i]):g} x its design level, torque limits x {min(TORQUE_SCALE[i]):g} to "
        f"{max(TORQUE_SCALE[i]):g}. {metrics['cases_stable']} of {len(rows)} cases are stable (settled, or "
        f"converging: final joint error below {cc.FINAL_FRACTION[i]:g} of the move, no growing oscillation and "
        "no torque at its limit in the last window).",
        " ".join(per),
        "Each case also reports the spectral radius of the sampled linear loop at the target (nominal controller, "
        "perturbed plant); above 1 the loop is locally unstable even where saturation keeps the run bounded."
        + (" Quick run: short manoeuvre, few plants; the arm has not settled at the end." if quick else ""),
    ])
    success = not errors and nominal_ok
    message = (f"{metrics['cases_stable']} of {len(rows)} cases stable" if success else
               "; ".join(([f"{len(errors)} cases raised errors"] if errors else [])
                         + ([f"nominal plant not stable with {', '.join(nominal_failed)}"] if nominal_failed else [])))
    return StudyResult(
        name=NAME, title=TITLE, summary=summary, figures=figures, tables=[matrix, long], metrics=metrics,
        success=success, status="success" if success else "check-failed", message=message,
        seeds={"lqg_sensor_noise": cc.SEED}, data=data)


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
