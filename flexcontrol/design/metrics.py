"""Performance metrics of rest-to-rest manoeuvres on the nonlinear simulator.

:func:`evaluate` runs one controller through one :class:`Manoeuvre` and returns a frozen
:class:`MetricsResult`; :func:`manoeuvre_metrics` computes the same metrics from any
trajectory, so that different controllers compare on equal terms.

Metrics (keys of ``MetricsResult.metrics``):

* ``settling_time_s``: last time the error leaves the band ``settle_tol`` (joint error in rad
  for joint manoeuvres, tip distance in m for tip manoeuvres); inf if it never settles;
* ``overshoot_pct``: largest excursion past the target along the move, % of the move;
* ``peak_torque1_nm``, ``peak_torque2_nm``: largest |tau_i|, N m;
* ``tip_rms_error_m``: RMS distance of the tip from its target over the run, m;
* ``residual_vibration_m``: largest tip distance from the target in the last ``window`` s, m;
* ``effort_n2m2s``: ``int (tau1^2 + tau2^2) dt``, N^2 m^2 s;
* ``energy_j``: actuator work ``int |tau . theta_dot| dt``, J;
* ``final_joint_error_rad``: largest |theta_i - theta_target_i| at the end, rad;
* ``step_time_s``: wall time per controller sample of the whole simulation, s;
* ``controller_time_s``: wall time of one controller call (Python call), s.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.design.laws import design_lqr
>>> from flexcontrol.design.metrics import Manoeuvre, evaluate
>>> arm = Arm.from_preset()
>>> m = Manoeuvre(start=(0.0, 0.3), target=(0.2, 0.5), duration=3.0)
>>> r = evaluate(arm, design_lqr(arm, theta_ref=m.target), m)
>>> r.success, r.metrics["peak_torque1_nm"] > 0
(True, True)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.linear.system import check_configuration
from flexcontrol.model.arm import Arm

__all__ = ["Manoeuvre", "MetricsResult", "evaluate", "manoeuvre_metrics", "METRIC_KEYS"]

METRIC_KEYS = ("settling_time_s", "overshoot_pct", "peak_torque1_nm", "peak_torque2_nm", "tip_rms_error_m",
               "residual_vibration_m", "effort_n2m2s", "energy_j", "final_joint_error_rad", "step_time_s",
               "controller_time_s")


@dataclass(frozen=True)
class Manoeuvre:
    """A rest-to-rest move from ``start`` to ``target`` joint angles (rad).

    Parameters
    ----------
    start, target : (float, float)
        Joint configurations at rest, rad.
    duration : float
        Simulated time, s.
    kind : {"joint", "tip"}
        Whether settling and overshoot are judged on the joint angles or on the tip position.
    settle_tol : float, optional
        Settling band: rad for joint manoeuvres, m for tip manoeuvres (default 2 % of the move).
    window : float
        Length of the final window for the residual vibration, s.
    """

    start: tuple[float, float] = (0.0, 0.0)
    target: tuple[float, float] = (0.2, 0.2)
    duration: float = 5.0
    kind: str = "joint"
    settle_tol: float | None = None
    window: float = 1.0

    def __post_init__(self):
        for name in ("start", "target"):
            v = getattr(self, name)
            try:
                a = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                raise InputError(name, v, "must be two joint angles in rad") from None
            if len(a) != 2 or not all(math.isfinite(x) for x in a):
                raise InputError(name, v, "must be two finite joint angles in rad")
            object.__setattr__(self, name, a)
        for name in ("duration", "window"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InputError(name, v, "must be a duration > 0 in s")
        if self.window >= self.duration:
            raise InputError("window", self.window, f"must be shorter than the duration ({self.duration} s)")
        if self.kind not in ("joint", "tip"):
            raise InputError("kind", self.kind, "must be 'joint' or 'tip'")
        if self.settle_tol is not None:
            v = self.settle_tol
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InputError("settle_tol", v, "must be > 0 (rad or m)")


@dataclass(frozen=True, eq=False)
class MetricsResult:
    """Metrics of one controller on one manoeuvre.

    Attributes
    ----------
    name : str
        Controller label.
    metrics : dict
        See the module docstring (SI units in the key names).
    trajectory : Trajectory
        The simulated run.
    success, status, message
        The simulation outcome; metrics of a failed run describe the part that was simulated.
    """

    name: str
    metrics: dict
    trajectory: Any
    success: bool
    status: str
    message: str
    manoeuvre: Manoeuvre = field(default_factory=Manoeuvre)


def manoeuvre_metrics(arm: Arm, trajectory, manoeuvre: Manoeuvre, *, controller_time: float = math.nan) -> dict:
    """Metrics of a trajectory against a manoeuvre's target (see the module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm, simulate
    >>> arm = Arm.from_preset()
    >>> tr = simulate(arm, np.zeros(6), duration=2.0)
    >>> m = manoeuvre_metrics(arm, tr, Manoeuvre(start=(0, 0), target=(0, 0), duration=2.0))
    >>> m["tip_rms_error_m"], m["effort_n2m2s"]
    (0.0, 0.0)
    """
    if not isinstance(arm, Arm):
        raise InputError("arm", type(arm).__name__, "must be an Arm")
    if not isinstance(manoeuvre, Manoeuvre):
        raise InputError("manoeuvre", type(manoeuvre).__name__, "must be a Manoeuvre")
    t, q, qd, u, tip = trajectory.t, trajectory.q, trajectory.qd, trajectory.u, trajectory.tip
    th0 = np.array(manoeuvre.start)
    th1 = np.array(manoeuvre.target)
    q_target = np.zeros(arm.nq)
    q_target[:2] = th1
    q_start = np.zeros(arm.nq)
    q_start[:2] = th0
    p1 = arm.tip_position(q_target)
    p0 = arm.tip_position(q_start)
    tip_err = np.linalg.norm(tip - p1, axis=1)
    if manoeuvre.kind == "joint":
        move = th1 - th0
        size = float(np.max(np.abs(move)))
        err = np.max(np.abs(q[:, :2] - th1), axis=1)
        tol = manoeuvre.settle_tol if manoeuvre.settle_tol is not None else max(0.02 * size, 1e-4)
        over = 0.0
        for i in range(2):
            if abs(move[i]) > 0:
                over = max(over, float(np.max((q[:, i] - th1[i]) * np.sign(move[i]))) / abs(move[i]))
    else:
        dvec = p1 - p0
        size = float(np.linalg.norm(dvec))
        err = tip_err
        tol = manoeuvre.settle_tol if manoeuvre.settle_tol is not None else max(0.02 * size, 1e-5)
        over = float(np.max((tip - p1) @ (dvec / size))) / size if size > 0 else 0.0
    outside = np.nonzero(err > tol)[0]
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(t) - 1:
        settling = math.inf
    else:
        settling = float(t[outside[-1] + 1] - t[0])
    dt = np.diff(t)
    uu = u[:-1]
    effort = float(np.sum(np.sum(uu ** 2, axis=1) * dt)) if len(dt) else 0.0
    power = np.abs(np.sum(uu * qd[:-1, :2], axis=1))
    energy = float(np.sum(power * dt)) if len(dt) else 0.0
    last = t >= t[-1] - manoeuvre.window
    steps = max(len(t) - 1, 1)
    wall = float(trajectory.info.get("wall_time_s", math.nan)) if isinstance(trajectory.info, dict) else math.nan
    return {
        "settling_time_s": settling,
        "overshoot_pct": 100.0 * max(over, 0.0),
        "peak_torque1_nm": float(np.max(np.abs(u[:, 0]))),
        "peak_torque2_nm": float(np.max(np.abs(u[:, 1]))),
        "tip_rms_error_m": float(np.sqrt(np.mean(tip_err ** 2))),
        "residual_vibration_m": float(np.max(tip_err[last])),
        "effort_n2m2s": effort,
        "energy_j": energy,
        "final_joint_error_rad": float(np.max(np.abs(q[-1, :2] - th1))),
        "step_time_s": wall / steps,
        "controller_time_s": float(controller_time),
    }


def _controller_time(controller, sensor, trajectory, n: int = 200) -> float:
    """Mean wall time of one controller call on recorded states (memory reset before and after)."""
    X = trajectory.x
    k = min(n, len(X))
    if hasattr(controller, "reset"):
        controller.reset()
    ys = [X[i] if sensor is None else sensor(float(trajectory.t[i]), X[i].copy()) for i in range(k)]
    start = time.perf_counter()
    for i in range(k):
        controller(float(trajectory.t[i]), ys[i])
    elapsed = (time.perf_counter() - start) / max(k, 1)
    if hasattr(controller, "reset"):
        controller.reset()
    return elapsed


def evaluate(arm: Arm, controller, manoeuvre: Manoeuvre, *, name: str | None = None, sensor=None,
             rate: float = 1000.0, method: str = "dop853") -> MetricsResult:
    """Run a controller through a manoeuvre on the nonlinear simulator and compute its metrics.

    Parameters
    ----------
    arm : Arm
        The arm.
    controller : callable or Design
        ``u = controller(t, y)``, or a design result from :mod:`flexcontrol.design.laws` (its
        controller, sensor model and rate are used).
    manoeuvre : Manoeuvre
        Start, target and duration.
    name : str, optional
        Label (default: the design's name or the controller's class name).
    sensor : callable, optional
        Sensor model ``y = sensor(t, x)`` (default: full state, or the design's sensor).
    rate : float
        Controller rate, Hz (a design's own rate takes precedence).
    method : str
        Integrator of :func:`flexcontrol.simulate`.

    Returns
    -------
    MetricsResult
    """
    from flexcontrol.sim.simulator import simulate

    if not isinstance(arm, Arm):
        raise InputError("arm", type(arm).__name__, "must be an Arm")
    if not isinstance(manoeuvre, Manoeuvre):
        raise InputError("manoeuvre", type(manoeuvre).__name__, "must be a Manoeuvre")
    check_configuration(arm, manoeuvre.start, field_name="manoeuvre.start")
    check_configuration(arm, manoeuvre.target, field_name="manoeuvre.target")
    label = name
    if hasattr(controller, "controller") and hasattr(controller, "x_ref"):
        design = controller
        label = label or design.name
        sensor = sensor if sensor is not None else getattr(design, "sensor", None)
        rate = getattr(design, "rate", rate)
        controller = design.controller
    if not callable(controller):
        raise InputError("controller", controller, "must be callable as u = controller(t, y) or a Design")
    label = label or type(controller).__name__
    q0 = np.zeros(arm.nq)
    q0[:2] = manoeuvre.start
    tr = simulate(arm, q0, duration=manoeuvre.duration, controller=controller, rate=rate, sensor=sensor,
                  method=method)
    ct_ = _controller_time(controller, sensor, tr)
    m = manoeuvre_metrics(arm, tr, manoeuvre, controller_time=ct_)
    return MetricsResult(name=label, metrics=m, trajectory=tr, success=tr.success, status=tr.status,
                         message=tr.message, manoeuvre=manoeuvre)
