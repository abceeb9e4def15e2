"""The setup the built-in studies share: the manoeuvre, limits, rates, gains and seeds.

Studies import this module instead of each other, so each study script stays readable on its own.
Every number is SI (rad, N m, s, Hz).
"""

from __future__ import annotations

import numpy as np

#: Torque saturation of the simulator and torque constraints of the MPC problems, N m.
TORQUE_LIMIT = (2.0, 1.0)
#: Simulator (and linear controllers') sample rate, Hz.
SIM_RATE = 1000.0
#: MPC rate, Hz (torque held in between).
MPC_RATE = 100.0
#: Joint PD gains (N m/rad, N m s/rad).
PD_GAINS = ((4.0, 2.0), (1.2, 0.15))
#: Pole placement: damping ratios asked of the flexible modes (at their pinned frequencies).
PLACE_FLEXIBLE = (0.1, 0.05, 0.01, 0.01)
#: Seed of the LQG sensor noise.
SEED = 20240611


class HeldController:
    """Run ``controller`` at ``rate`` inside a faster sampled loop, holding its torque in between.

    The simulator samples at ``sim_rate``; ``controller`` is called at every ``sim_rate / rate``-th
    sample (an integer) and its last output is returned at the others.

    Examples
    --------
    >>> import numpy as np
    >>> calls = []
    >>> h = HeldController(lambda t, y: calls.append(t) or np.array([t, 0.0]), rate=100.0, sim_rate=1000.0)
    >>> h.reset(); [float(h(k / 1000.0, None)[0]) for k in (0, 5, 10)], len(calls)
    ([0.0, 0.0, 0.01], 2)
    """

    def __init__(self, controller, *, rate: float, sim_rate: float):
        ratio = sim_rate / rate
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"the simulator rate {sim_rate:g} Hz must be a multiple of the controller rate {rate:g} Hz")
        self.controller, self.rate, self.sim_rate, self.ratio = controller, float(rate), float(sim_rate), int(round(ratio))
        self._u = None

    def reset(self) -> None:
        if hasattr(self.controller, "reset"):
            self.controller.reset()
        self._u = None

    def __call__(self, t: float, y) -> np.ndarray:
        n = int(round(float(t) * self.sim_rate))
        if self._u is None or n % self.ratio == 0:
            self._u = np.array(self.controller(t, y), dtype=float).reshape(2)
        return self._u.copy()




def slug(name: str) -> str:
    """A file- and key-safe name: ``"joint PD" -> "joint_pd"``."""
    return "".join(c if c.isalnum() else "_" for c in name.lower()).strip("_")


def undamped(arm):
    """The same arm with all modal damping set to zero."""
    import dataclasses

    from flexcontrol import Arm

    p = arm.parameters
    return Arm(dataclasses.replace(
        p, link1=dataclasses.replace(p.link1, damping=(0.0,) * p.link1.modes),
        link2=dataclasses.replace(p.link2, damping=(0.0,) * p.link2.modes)))


# ------------------------------------------------------------------ evaluation on the truth plant
#: The plant every controller is evaluated on: the exact (untruncated) model with three modes per
#: link, while the designs use the explicit two-mode model (a plant that is not the design model).
PLANT_SPEC = "exact:3"

#: Outcome classes of a closed-loop run, in the order of tables.
OUTCOMES = ("settled", "not settled", "unstable", "model-invalid", "failed")

#: Wall-time metrics: measured, not reproducible bit for bit, so kept out of swept results.
TIMING_KEYS = ("step_time_s", "controller_time_s")


def plant_for(arm, spec: str = PLANT_SPEC):
    """The evaluation plant of ``arm`` (see :data:`PLANT_SPEC`)."""
    from flexcontrol import plant_from_spec

    return plant_from_spec(arm, spec)


def classify(status: str, metrics: dict) -> str:
    """The outcome class of a run (:data:`OUTCOMES`), from its simulation status and metrics.

    ``model-invalid`` (the plant model left its validity region) is never counted as an
    instability; ``unstable`` is a diverging or growing run on a valid model.

    Examples
    --------
    >>> classify("success", {"tip_settling_time_s": 1.2}), classify("model-invalid", {})
    ('settled', 'model-invalid')
    >>> classify("diverged", {}), classify("success", {"tip_settling_time_s": float("inf")})
    ('unstable', 'not settled')
    """
    import math

    if status == "success":
        return "settled" if math.isfinite(metrics.get("tip_settling_time_s", math.inf)) else "not settled"
    if status == "model-invalid":
        return "model-invalid"
    if status in ("diverged", "unstable"):
        return "unstable"
    return "failed"


def run_closed_loop(arm, plant, name: str, man, *, torque_limit, label: str | None = None, **options) -> dict:
    """Design controller ``name`` (:mod:`flexcontrol.controllers`) on ``arm``, run ``man`` on ``plant``.

    Returns a record: label, trajectory, metrics (SI keys), outcome, verdict and its reason, and for
    linear designs their loop margins, for MPC the solver statistics.
    """
    from flexcontrol import build_controller, simulate
    from flexcontrol.design import loop_margins, manoeuvre_metrics
    from flexcontrol.design.metrics import verdict
    from flexcontrol.design.verdicts import torque_chatter

    from flexcontrol.design.metrics import METRIC_KEYS
    from flexcontrol.errors import FlexcontrolError

    try:
        ctrl = build_controller(name, arm, target=man.target, torque_limit=torque_limit, **options)
    except FlexcontrolError as err:  # no design meets its rule on this arm: a result, classified as such
        msg = " ".join(str(err).split())
        return {"name": name, "label": label or name, "trajectory": None, "status": "design-failed", "message": msg,
                "metrics": dict.fromkeys(METRIC_KEYS, float("nan")) | {"tip_settling_time_s": float("inf")},
                "outcome": "failed", "passed": False, "reason": f"design failed: {msg}", "margins": None,
                "solver": None, "rate_hz": float("nan"), "on_plant": None, "plant_margins": None, "robust": None,
                "damping_needed": None}
    q0 = np.zeros(plant.nq)
    q0[:2] = man.start
    tr = simulate(plant, q0, duration=man.duration, controller=ctrl)
    metrics = manoeuvre_metrics(plant, tr, man)
    # saturation over the final window (the residual-vibration window) and limit-to-limit switching
    metrics |= torque_chatter(tr.t, tr.u, torque_limit, after=float(tr.t[-1]) - man.window)
    linear = linear_law(ctrl.design)
    margins = loop_margins(arm, linear) if linear is not None else None
    ok, reason = verdict(metrics, tr.status, man, margins)
    return {"name": name, "label": label or name, "trajectory": tr, "metrics": metrics, "status": tr.status,
            "message": tr.message, "outcome": classify(tr.status, metrics), "passed": bool(ok), "reason": reason,
            "margins": margins, "solver": ctrl.statistics(), "rate_hz": ctrl.rate, **plant_analysis(linear)}


def linear_law(design):
    """The linear loop a controller's margins and plant checks are computed on: a linear design
    itself, an MPC's unconstrained law (:func:`flexcontrol.mpc.analysis.unconstrained_design`),
    else None."""
    from flexcontrol.design import Design

    if isinstance(design, Design):
        return design
    if hasattr(design, "problem") and hasattr(design, "statistics"):
        from flexcontrol.mpc.analysis import unconstrained_design

        return unconstrained_design(design)
    return None


#: Plants drawn for the robust-stability fraction of each linear design in the study tables.
ROBUST_SAMPLES = 32


def plant_analysis(design) -> dict:
    """A linear design on its check plant and over the plant set (:mod:`flexcontrol.design.onplant`):
    ``{"on_plant": OnPlantResult, "plant_margins": MarginsResult, "robust": RobustStability,
    "damping_needed": float}``, each None when the design is not a linear one the analysis models."""
    from flexcontrol.design import Design
    from flexcontrol.design.onplant import damping_needed, on_plant, plant_margins, robust_stability

    none = {"on_plant": None, "plant_margins": None, "robust": None, "damping_needed": None}
    if not isinstance(design, Design) or design.loop is None:
        return none
    try:
        return {"on_plant": on_plant(design), "plant_margins": plant_margins(design),
                "robust": robust_stability(design, samples=ROBUST_SAMPLES), "damping_needed": damping_needed(design)}
    except ValueError:     # a controller with states the analysis does not model
        return none
