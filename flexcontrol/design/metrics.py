"""Performance metrics of rest-to-rest manoeuvres on the nonlinear simulator.

:func:`evaluate` runs one controller through one :class:`Manoeuvre` and returns a frozen
:class:`MetricsResult`; :func:`manoeuvre_metrics` computes the same metrics from any
trajectory, so that different controllers compare on equal terms.

Metrics (keys of ``MetricsResult.metrics``):

* ``settling_time_s``: last time the error leaves the band ``settle_tol`` (joint error in rad
  for joint manoeuvres, tip distance in m for tip manoeuvres); inf if it never settles;
* ``tip_settling_time_s``: the same for the tip, always: the tip within ``tip_band`` (m) of its
  target and staying there; inf if it never settles;
* ``overshoot_pct``: largest excursion past the target along the move, % of the move (joints
  for joint manoeuvres, tip for tip manoeuvres);
* ``tip_overshoot_pct``, ``joint_overshoot_pct``: both, always;
* ``steady_offset_m``: distance of the tip's mean over the last ``window`` s from its target, m;
* ``peak_torque1_nm``, ``peak_torque2_nm``, ``rms_torque_nm``: largest |tau_i| and the RMS of |tau|, N m;
* ``peak_deflection_m``: largest link tip deflection |w_i| (phi_e . delta_i), m;
* ``tip_rms_error_m``: RMS distance of the tip from its target over the run, m;
* ``residual_vibration_m``: RMS of the tip's oscillation about its own mean over the last
  ``window`` s (vibration, not offset), m;
* ``effort_n2m2s``: ``int (tau1^2 + tau2^2) dt``, N^2 m^2 s;
* ``energy_j``: actuator work ``int |tau . theta_dot| dt``, J;
* ``final_joint_error_rad``: largest |theta_i - theta_target_i| at the end, rad;
* ``step_time_s``: wall time per controller sample of the whole simulation, s;
* ``controller_time_s``: wall time of one controller call (Python call), s.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.design import design_lqr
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
from flexcontrol.sim.protocols import ControlLaw, SampledController, Sensor, StatefulControlLaw

__all__ = ["Manoeuvre", "MetricsResult", "evaluate", "manoeuvre_metrics", "verdict", "settling_time", "METRIC_KEYS"]

METRIC_KEYS = ("settling_time_s", "tip_settling_time_s", "overshoot_pct", "tip_overshoot_pct",
               "joint_overshoot_pct", "steady_offset_m", "peak_torque1_nm", "peak_torque2_nm", "rms_torque_nm",
               "peak_deflection_m", "tip_rms_error_m", "residual_vibration_m", "effort_n2m2s", "energy_j",
               "final_joint_error_rad", "step_time_s", "controller_time_s")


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
    tip_band : float
        Tip settling band, m (default 1 mm).
    max_overshoot_pct : float
        Largest tip overshoot a passing design may have, % of the move.
    min_gain_margin : float
        Smallest upper gain margin a passing design may have (when margins are given).
    min_phase_margin_deg : float
        Smallest phase margin a passing design may have, deg (when margins are given).
    """

    start: tuple[float, float] = (0.0, 0.0)
    target: tuple[float, float] = (0.2, 0.2)
    duration: float = 5.0
    kind: str = "joint"
    settle_tol: float | None = None
    window: float = 1.0
    tip_band: float = 1e-3
    max_overshoot_pct: float = 10.0
    min_gain_margin: float = 2.0
    min_phase_margin_deg: float = 30.0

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
        for name in ("tip_band", "max_overshoot_pct", "min_gain_margin", "min_phase_margin_deg"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InputError(name, v, "must be a finite number > 0")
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
    passed, reason
        The :func:`verdict` on the manoeuvre: pass only if stable on the plant, settled, and within
        the overshoot and margin thresholds; otherwise the reason.
    margins : MarginsResult or None
        The design's loop margins (designs with a loop model).
    """

    name: str
    metrics: dict
    trajectory: Any
    success: bool
    status: str
    message: str
    manoeuvre: Manoeuvre = field(default_factory=Manoeuvre)
    passed: bool = False
    reason: str = ""
    margins: Any = None


def settling_time(t, err, tol) -> float:
    """Time after which ``err`` stays within ``tol``, from ``t[0]`` (s; 0 if always, inf if it ends
    outside)."""
    outside = np.nonzero(err > tol)[0]
    if len(outside) == 0:
        return 0.0
    if outside[-1] == len(t) - 1:
        return math.inf
    return float(t[outside[-1] + 1] - t[0])


def _overshoots(q, tip, th0, th1, p0, p1) -> tuple[float, float]:
    """(joint, tip) overshoot past the target along the move, fractions of the move."""
    move = th1 - th0
    joint = 0.0
    for i in range(2):
        if abs(move[i]) > 0:
            joint = max(joint, float(np.max((q[:, i] - th1[i]) * np.sign(move[i]))) / abs(move[i]))
    dvec = p1 - p0
    size = float(np.linalg.norm(dvec))
    tip_o = float(np.max((tip - p1) @ (dvec / size))) / size if size > 0 else 0.0
    return max(joint, 0.0), max(tip_o, 0.0)


def _deflections(arm, q) -> np.ndarray:
    n1 = arm.modes[0].n
    w1 = q[:, 2:2 + n1] @ np.asarray(arm.modes[0].phi_e)
    w2 = q[:, 2 + n1:] @ np.asarray(arm.modes[1].phi_e)
    return np.column_stack([w1, w2])


def manoeuvre_metrics(arm: Arm, trajectory, manoeuvre: Manoeuvre, *, controller_time: float = math.nan) -> dict:
    """Metrics of a trajectory against a manoeuvre's target (see the module docstring).

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm, simulate
    >>> arm = Arm.from_preset()
    >>> tr = simulate(arm, np.zeros(6), duration=2.0)
    >>> m = manoeuvre_metrics(arm, tr, Manoeuvre(start=(0, 0), target=(0, 0), duration=2.0))
    >>> m["tip_rms_error_m"], m["effort_n2m2s"], m["tip_settling_time_s"]
    (0.0, 0.0, 0.0)
    """
    if not isinstance(arm, Arm):
        raise InputError("arm", type(arm).__name__, "must be an Arm")
    if not isinstance(manoeuvre, Manoeuvre):
        raise InputError("manoeuvre", type(manoeuvre).__name__, "must be a Manoeuvre")
    t, q, qd, u, tip = trajectory.t, trajectory.q, trajectory.qd, trajectory.u, trajectory.tip
    th0, th1 = np.array(manoeuvre.start), np.array(manoeuvre.target)
    p0, p1 = (arm.tip_position(np.r_[th, np.zeros(arm.nq - 2)]) for th in (th0, th1))
    tip_err = np.linalg.norm(tip - p1, axis=1)
    joint_o, tip_o = _overshoots(q, tip, th0, th1, p0, p1)
    if manoeuvre.kind == "joint":
        size = float(np.max(np.abs(th1 - th0)))
        err = np.max(np.abs(q[:, :2] - th1), axis=1)
        tol = manoeuvre.settle_tol if manoeuvre.settle_tol is not None else max(0.02 * size, 1e-4)
    else:
        err = tip_err
        tol = manoeuvre.settle_tol if manoeuvre.settle_tol is not None else max(0.02 * float(np.linalg.norm(p1 - p0)), 1e-5)
    dt = np.diff(t)
    uu = u[:-1]
    effort = float(np.sum(np.sum(uu ** 2, axis=1) * dt)) if len(dt) else 0.0
    energy = float(np.sum(np.abs(np.sum(uu * qd[:-1, :2], axis=1)) * dt)) if len(dt) else 0.0
    last = t >= t[-1] - manoeuvre.window
    tail = tip[last]
    steps = max(len(t) - 1, 1)
    wall = float(trajectory.info.get("wall_time_s", math.nan)) if isinstance(trajectory.info, dict) else math.nan
    return {
        "settling_time_s": settling_time(t, err, tol),
        "tip_settling_time_s": settling_time(t, tip_err, manoeuvre.tip_band),
        "overshoot_pct": 100.0 * (joint_o if manoeuvre.kind == "joint" else tip_o),
        "tip_overshoot_pct": 100.0 * tip_o,
        "joint_overshoot_pct": 100.0 * joint_o,
        "steady_offset_m": float(np.linalg.norm(np.mean(tail, axis=0) - p1)),
        "peak_torque1_nm": float(np.max(np.abs(u[:, 0]))),
        "peak_torque2_nm": float(np.max(np.abs(u[:, 1]))),
        "rms_torque_nm": float(np.sqrt(np.mean(np.sum(u ** 2, axis=1)))),
        "peak_deflection_m": float(np.max(np.abs(_deflections(arm, q)))),
        "tip_rms_error_m": float(np.sqrt(np.mean(tip_err ** 2))),
        "residual_vibration_m": float(np.sqrt(np.mean(np.sum((tail - np.mean(tail, axis=0)) ** 2, axis=1)))),
        "effort_n2m2s": effort,
        "energy_j": energy,
        "final_joint_error_rad": float(np.max(np.abs(q[-1, :2] - th1))),
        "step_time_s": wall / steps,
        "controller_time_s": float(controller_time),
    }


def verdict(metrics: dict, status: str, manoeuvre: Manoeuvre, margins=None) -> tuple[bool, str]:
    """Whether a run passes its manoeuvre, and why not.

    A design passes only if the run succeeded on the plant (status ``"success"``), the tip
    settled (``tip_settling_time_s`` finite), its tip overshoot is at most
    ``manoeuvre.max_overshoot_pct``, it does not chatter between its torque limits (when
    ``metrics`` has the keys of :func:`~flexcontrol.design.verdicts.torque_chatter`, judged by
    the default :class:`~flexcontrol.design.verdicts.PerformanceRules`), and, when ``margins`` (a
    :class:`~flexcontrol.design.margins.MarginsResult`) are given, every channel's upper gain
    margin and phase margin meet the manoeuvre's thresholds.

    Returns
    -------
    (bool, str)
        The verdict and its reason (``"pass"`` or the first failed condition, with the numbers).

    Examples
    --------
    >>> verdict({"tip_settling_time_s": 1.0, "tip_overshoot_pct": 30.0}, "success", Manoeuvre())
    (False, 'tip overshoot 30 % > 10 %')
    """
    if status != "success":
        kind = "model invalid" if status == "model-invalid" else status
        return False, f"run did not succeed on the plant ({kind})"
    if not math.isfinite(metrics["tip_settling_time_s"]):
        return False, f"tip not settled within {manoeuvre.tip_band * 1e3:g} mm by the end"
    if metrics["tip_overshoot_pct"] > manoeuvre.max_overshoot_pct:
        return False, f"tip overshoot {metrics['tip_overshoot_pct']:.3g} % > {manoeuvre.max_overshoot_pct:g} %"
    if "at_limit_fraction_after" in metrics or "limit_switches_per_s" in metrics:
        from flexcontrol.design.verdicts import PerformanceRules, performance_verdict

        keys = ("at_limit_fraction_after", "limit_switches_per_s")
        ok, reasons = performance_verdict({k: metrics[k] for k in keys if k in metrics}, PerformanceRules())
        if not ok:
            return False, reasons[0]
    if margins is not None:
        if not margins.success:
            return False, f"margins: {margins.message}"
        for ch, m in margins.channels.items():
            if m.gain_margin_upper < manoeuvre.min_gain_margin:
                return False, f"{ch} upper gain margin {m.gain_margin_upper:.3g} < {manoeuvre.min_gain_margin:g}"
            if m.phase_margin_deg < manoeuvre.min_phase_margin_deg:
                return False, f"{ch} phase margin {m.phase_margin_deg:.3g} deg < {manoeuvre.min_phase_margin_deg:g} deg"
    return True, "pass"


def _controller_time(controller: ControlLaw, sensor: Sensor | None, trajectory, n: int = 200) -> float:
    """Mean wall time of one controller call on recorded states (memory reset before and after)."""
    X = trajectory.x
    k = min(n, len(X))
    if isinstance(controller, StatefulControlLaw):
        controller.reset()
    ys = [X[i] if sensor is None else sensor(float(trajectory.t[i]), X[i].copy()) for i in range(k)]
    start = time.perf_counter()
    for i in range(k):
        controller(float(trajectory.t[i]), ys[i])
    elapsed = (time.perf_counter() - start) / max(k, 1)
    if isinstance(controller, StatefulControlLaw):
        controller.reset()
    return elapsed


def evaluate(arm: Arm, controller: ControlLaw | SampledController, manoeuvre: Manoeuvre, *, name: str | None = None,
             sensor: Sensor | None = None,
             rate: float = 1000.0, method: str = "dop853", plant: Arm | None = None) -> MetricsResult:
    """Run a controller through a manoeuvre on the nonlinear simulator and compute its metrics.

    Parameters
    ----------
    arm : Arm
        The arm.
    controller : callable or Design
        ``u = controller(t, y)``, or a design result from :mod:`flexcontrol.design` (its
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
    plant : Arm, optional
        The plant to run on (default: ``arm``); a design is then passed whole to the simulator,
        which maps the plant state onto the design model.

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
    design: Any = None       # a Design (or another sampled controller with a reference state)
    if hasattr(controller, "controller") and hasattr(controller, "x_ref"):
        design = controller
        label = label or design.name
        sensor = sensor if sensor is not None else getattr(design, "sensor", None)
        rate = getattr(design, "rate", rate)
        controller = design.controller
    if not callable(controller):
        raise InputError("controller", controller, "must be callable as u = controller(t, y) or a Design")
    label = label or type(controller).__name__
    target = arm if plant is None else plant
    q0 = np.zeros(target.nq)
    q0[:2] = manoeuvre.start
    if plant is None or design is None:
        tr = simulate(target, q0, duration=manoeuvre.duration, controller=controller, rate=rate, sensor=sensor,
                      method=method)
    else:
        tr = simulate(target, q0, duration=manoeuvre.duration, controller=design, method=method)
    ct_ = _controller_time(controller, sensor, tr) if plant is None else math.nan
    m = manoeuvre_metrics(target, tr, manoeuvre, controller_time=ct_)
    margins = None
    if design is not None and getattr(design, "loop", None) is not None:
        from flexcontrol.design.margins import loop_margins

        margins = loop_margins(arm, design)
    passed, reason = verdict(m, tr.status, manoeuvre, margins)
    return MetricsResult(name=label, metrics=m, trajectory=tr, success=tr.success, status=tr.status,
                         message=tr.message, manoeuvre=manoeuvre, passed=passed, reason=reason, margins=margins)
