"""The nonlinear simulator.

:func:`simulate` integrates a plant (an :class:`~flexcontrol.model.arm.Arm`, explicit or exact)
from an initial state under an open-loop torque profile, a sampled-data controller (zero-order
hold at ``rate``), or both (feedforward + feedback), with torque saturation. Integration is
compiled (see :mod:`flexcontrol.sim.engine`):

* ``"dop853"`` (default): adaptive Dormand-Prince 8(5,3), tolerances ``rtol``/``atol``;
* ``"rk4"``: fixed-step classical Runge-Kutta with at least ``substeps`` steps per sample, and
  as many as the plant's highest natural frequency needs (:func:`rk4_substeps`: the step is
  the plant's, never the controller rate's alone);
* ``"bdf"``: stiff-capable variable-order BDF (SUNDIALS CVODES through CasADi), for models with
  many or heavily damped modes.

Controllers follow the sampled-controller protocol (declared in :mod:`flexcontrol.sim.protocols`):
a callable ``u = controller(t, y)`` (:class:`~flexcontrol.sim.protocols.ControlLaw`), a
:class:`~flexcontrol.sim.feedback.LinearStateFeedback` (run in C), or an object with attributes
``controller``, ``rate`` (Hz), ``sensor``, ``arm`` (its design model), ``torque_limit`` and
optionally ``feedforward`` (``t -> u``) (:class:`~flexcontrol.sim.protocols.SampledController`,
of which only ``controller`` is required here). When the design model differs from the plant,
the plant state is mapped onto the design model's coordinates
(:func:`flexcontrol.model.plant.state_map`) before the sensor and the controller see it.

A finite-element plant (:class:`~flexcontrol.model.fem.FEMPlant`, ``plant_from_spec(arm,
"fem:N")``) takes the same arguments and loop resolution and integrates itself (Exudyn's
generalized-alpha at the plant's step; ``method``, ``rtol``, ``atol``, ``substeps`` and
``max_steps`` do not apply); the controller sees its state projected onto the design model's
modes (:meth:`~flexcontrol.model.fem.FEMPlant.design_state`), the trajectory's ``q``, ``qd`` are
in its view's coordinates (the exact model with 3 modes per link), ``info["model"]`` is
``"fem:N"``, and a failed implicit step ends the run with status ``"fem-step-failed"``.

Every accepted step checks the model's validity (finite state, tip deflections within
``max_deflection`` x length, B(q) positive definite). A run that stops returns the trajectory up
to the stop (its last row is the last valid state, with the torque applied then) with
``success=False`` and a status: ``"diverged"`` (non-finite), ``"model-invalid"`` (the model
broke down: B(q) not positive definite or a deflection out of range; the message names time,
deflection and smallest eigenvalue of B), ``"step-size"``, ``"max-steps"``, ``"model-error"``,
``"controller-error"`` (the torque became non-finite, or the sensor or controller raised: the
message names the exception and the time; the samples before it are kept); no NaN is returned.

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm, simulate
>>> arm = Arm.from_preset()
>>> tr = simulate(arm, np.zeros(6), duration=1.0, torque="pulse:0.1,0,0.5")
>>> tr.success, tr.q.shape
(True, (1001, 6))
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import Any
from collections.abc import Callable

import numpy as np

from flexcontrol.checks import finite_vector, integer, positive
from flexcontrol.errors import FlexcontrolWarning, InputError
from flexcontrol.limits import check_samples
from flexcontrol.model.arm import DEFAULT_MAX_DEFLECTION, Arm
from flexcontrol.model.plant import state_map
from flexcontrol.sim.engine import STATUS, engine_for
from flexcontrol.sim.feedback import LinearStateFeedback
from flexcontrol.sim.profiles import TorqueProfile
from flexcontrol.sim.protocols import (AffineScheduledLaw, ControlLaw, LinearScheduledLaw, LinearSensor, Plant,
                                       SampledController, Sensor, StatefulControlLaw)
from flexcontrol.sim.status import DriverCode, RunStatus
from flexcontrol.sim.trajectory import Trajectory

__all__ = ["simulate", "METHODS"]

#: Integrators by name.
METHODS = ("dop853", "rk4", "bdf")
#: Status code of a run whose sensor or controller raised (beyond the engine's codes).
RAISED = 100


@dataclass(frozen=True)
class _Loop:
    """The resolved sampled-data loop (controller protocol with overrides applied)."""

    controller: ControlLaw | None
    rate: float | None
    sensor: Sensor | None
    feedforward: Callable | None
    umax: np.ndarray | None
    S: np.ndarray | None  # plant state -> design state, None if the same coordinates
    design: Arm | None  # the controller's design model, if it declares one


def _torque_fn(torque) -> tuple[Callable | None, tuple[float, ...]]:
    if torque is None:
        return None, ()
    if isinstance(torque, str):
        torque = TorqueProfile.parse(torque)
    if isinstance(torque, TorqueProfile):
        return torque, torque.breakpoints
    if callable(torque):
        return torque, ()
    arr = np.asarray(torque, dtype=float)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise InputError("torque", torque, "must be a profile, a callable u(t) or two finite torques")
    return (lambda t, _a=arr: np.broadcast_to(_a, np.shape(t) + (2,)).copy()), ()


def _sample(fn, times: np.ndarray, name: str) -> np.ndarray:
    """``fn`` on the sample times, (n, 2) N m: vectorised if it returns exactly (n, 2) for the
    array of times (an (2, n) or ragged answer is not reinterpreted), else sample by sample."""
    n = len(times)
    try:
        out = np.asarray(fn(times), dtype=float)
    except (TypeError, ValueError, IndexError):
        out = None
    if out is None or out.shape != (n, 2) or n == 2:
        out = np.array([np.asarray(fn(float(t)), dtype=float).reshape(2) for t in times]).reshape(n, 2)
    if not np.all(np.isfinite(out)):
        raise InputError(name, "u(t)", "returned non-finite torques")
    return out


def _limit(torque_limit, arm: Arm):
    if torque_limit is None:   # the arm's own: [limits] torque and its drives' current limits
        from flexcontrol.model.actuators import torque_limits

        return torque_limits(arm.parameters)
    if torque_limit is False:
        return None
    umax = np.broadcast_to(np.asarray(torque_limit, dtype=float), (2,)).copy()
    if not np.all(np.isfinite(umax)) or np.any(umax <= 0):
        raise InputError("torque_limit", torque_limit, "must be positive torques in N m")
    return umax


def _resolve_loop(plant: Arm, controller: ControlLaw | SampledController | None, rate: float | None,
                  sensor: Sensor | None, torque_limit) -> _Loop:
    """Apply the sampled-controller protocol: attributes of ``controller``, overridden by the
    explicit keyword arguments of :func:`simulate`."""
    feedforward, S, design = None, None, None
    if controller is not None and not isinstance(controller, LinearStateFeedback) and hasattr(controller, "controller"):
        obj: Any = controller      # a SampledController, or an object with some of its attributes
        controller = obj.controller
        rate = getattr(obj, "rate", None) if rate is None else rate
        sensor = getattr(obj, "sensor", None) if sensor is None else sensor
        feedforward = getattr(obj, "feedforward", None)
        if torque_limit is None and getattr(obj, "torque_limit", None) is not None:
            torque_limit = obj.torque_limit
        design = getattr(obj, "arm", None)
        if isinstance(design, Arm) and design is not plant:
            S = state_map(design, plant)
            if S.shape[0] == S.shape[1] and np.allclose(S, np.eye(S.shape[0]), rtol=0, atol=1e-12):
                S = None
    if controller is not None and not callable(controller):
        raise InputError("controller", controller, "must be callable as u = controller(t, y) or carry one")
    if sensor is not None and not callable(sensor):
        raise InputError("sensor", sensor, "must be callable as y = sensor(t, x)")
    if feedforward is not None and not callable(feedforward):
        raise InputError("controller.feedforward", feedforward, "must be callable as u = feedforward(t)")
    return _Loop(controller, rate, sensor, feedforward, _limit(torque_limit, plant), S,
                 design if isinstance(design, Arm) else None)


def _grid(plant: Arm, duration: float, dt, loop: _Loop, breaks, max_memory) -> tuple[np.ndarray, float | None]:
    nx = 2 * plant.nq
    if loop.controller is None and loop.feedforward is None:
        if loop.rate is not None:
            raise InputError("rate", loop.rate, "needs a controller")
        step = 1e-3 if dt is None else positive("dt", dt)
        check_samples(duration / step + 1 + len(breaks), nx=nx, max_memory=max_memory,
                      cause=f" (duration {duration:g} s, output step {step:g} s)")
        grid = np.linspace(0.0, duration, max(1, int(round(duration / step))) + 1)
        extra = [b for b in breaks if 0.0 < b < duration]
        return (np.unique(np.concatenate([grid, extra])) if extra else grid), None
    if dt is not None:
        raise InputError("dt", dt, "is set by the controller rate (give rate instead)")
    rate = 1000.0 if loop.rate is None else positive("rate", loop.rate)
    check_samples(duration * rate + 1, nx=nx, max_memory=max_memory,
                  cause=f" (duration {duration:g} s at {rate:g} Hz)")
    n = int(round(duration * rate))
    if n < 1 or abs(n - duration * rate) > 1e-6 * max(1.0, duration * rate):
        raise InputError("duration", duration, f"must be a whole number of controller samples (rate {rate:g} Hz)")
    # the rate must resolve the modes the controller was designed on (a richer plant's extra
    # modes are unmodelled dynamics, not a sampling error)
    f_max = (loop.design or plant).highest_frequency_hz
    if rate < 2.0 * f_max:
        warnings.warn(f"rate = {rate:g} Hz cannot resolve the highest modelled mode ({f_max:.4g} Hz; "
                      f"Nyquist rate {2 * f_max:.4g} Hz)", FlexcontrolWarning, stacklevel=3)
    return np.arange(n + 1) / rate, rate


def _open_loop(arm, duration, dt, loop, torque, max_memory):
    """The output grid, the sample rate and the sampled open-loop torque (profile + feedforward)."""
    tfun, breaks = _torque_fn(torque)
    grid, rate = _grid(arm, duration, dt, loop, breaks, max_memory)
    uff = None if tfun is None else _sample(tfun, grid[:-1], "torque")
    if loop.feedforward is not None:
        uff = _sample(loop.feedforward, grid[:-1], "controller.feedforward") + (0.0 if uff is None else uff)
    return grid, rate, uff


#: Largest ``omega h`` of a fixed RK4 step on the plant's fastest mode. RK4 is stable to
#: ``omega h = 2.83`` on an undamped mode; at 0.25 its phase error is about 8e-6 rad and its
#: artificial damping 2e-6 per step on that mode (less on every slower one). Measured: linear MPC
#: at 100 Hz on exact:4 ends within 1e-5 rad of the adaptive DOP853 run with this step, 2e-3
#: rad off with twice the step.
RK4_OMEGA_H = 0.25


def rk4_substeps(plant: Plant, interval: float, requested: int = 1) -> int:
    """RK4 steps per sample ``interval`` (s): at least ``requested`` and enough that every step
    keeps ``omega h <= RK4_OMEGA_H`` on the plant's highest natural frequency (the plant's, not
    the controller's: a richer plant's extra modes must be integrated stably whatever the rate
    of the controller that drives it)."""
    w = 2.0 * math.pi * plant.highest_frequency_hz
    return max(int(requested), int(math.ceil(interval * w / RK4_OMEGA_H - 1e-9)))


def _options(method, rtol, atol, substeps, max_deflection, max_steps) -> dict:
    if method not in METHODS:
        raise InputError("method", method, f"is not an integrator (known: {', '.join(METHODS)})")
    return dict(method=method, rtol=positive("rtol", rtol), atol=positive("atol", atol),
                substeps=integer("substeps", substeps, low=1, high=10_000),
                max_deflection=positive("max_deflection", max_deflection),
                max_steps=integer("max_steps", max_steps, low=1))


def simulate(arm: Plant, q0, qd0=None, *, duration: float, torque=None,
             controller: ControlLaw | SampledController | None = None,
             rate: float | None = None, dt: float | None = None, sensor: Sensor | None = None,
             torque_limit=None, method: str = "dop853", rtol: float = 1e-8, atol: float = 1e-10,
             substeps: int = 4, max_deflection: float = DEFAULT_MAX_DEFLECTION, max_steps: int = 10_000_000,
             joint_limits: bool = False, progress: Callable[[float], None] | None = None,
             max_memory: float | None = None) -> Trajectory:
    """Simulate the nonlinear arm (the plant).

    Parameters
    ----------
    arm : Arm or FEMPlant
        The plant (explicit or exact model, any number of modes; or the finite-element arm, see
        the module docstring).
    q0, qd0 : array_like, shape (nq,)
        Initial coordinates (rad, m) and rates (rad/s, m/s; default zero).
    duration : float
        Simulated time, s (> 0; with a controller a whole number of samples).
    torque : str, TorqueProfile, callable or array_like, optional
        Open-loop torque (N m): a profile (see :mod:`flexcontrol.sim.profiles`), a function ``u(t)``
        (sampled on the grid and held), or two constant torques. Added to the controller's output.
    controller : callable, LinearStateFeedback or protocol object, optional
        See the module docstring; sampled at ``rate`` and held.
    rate : float, optional
        Controller sample rate, Hz (default: the controller object's, else 1000).
    dt : float, optional
        Output step without a controller, s (default 1e-3). Profile breakpoints are added to
        the grid so that torque jumps are integrated exactly.
    sensor : callable, optional
        ``y = sensor(t, x)``: what the controller sees (default: the full state x = (q, qd), in
        the design model's coordinates).
    torque_limit : array_like or False, optional
        Saturation |u_i| <= limit_i (N m) of the total torque, every kind of controller. Default:
        the controller object's, else the arm's ``limits.torque``; False: none.
    method : {"dop853", "rk4", "bdf"}
        Integrator (see module docstring).
    rtol, atol, max_steps : float, float, int
        Tolerances and step budget of the adaptive integrators.
    substeps : int
        Least RK4 steps per interval (1 to 10000); more when the plant needs them (:func:`rk4_substeps`).
    max_deflection : float
        Declared range of the model: tip deflection of each link over its length.
    joint_limits : bool
        End with status ``"joint-limit"`` when a joint leaves ``limits.theta1/theta2``.
    progress : callable, optional
        Called with the fraction done (0..1) from the sample loop.
    max_memory : float, optional
        Memory budget of the run, bytes (default ``$FLEXCONTROL_MAX_MEMORY``, else 2 GiB; see
        :mod:`flexcontrol.limits`). A request whose output grid would need more (about
        ``8 (3 nx + 16)`` bytes per sample of ``nx`` states), or more than 2**31 - 2 samples, is
        refused with an InputError before anything is allocated.

    Returns
    -------
    Trajectory
        ``t, q, qd, u, tip, energy`` and ``success, status, message, info``.
    """
    if not isinstance(arm, Arm):
        fem = _fem_plant_type()
        if fem is None or not isinstance(arm, fem):
            raise InputError("arm", type(arm).__name__, "must be an Arm or a FEMPlant")
        return _simulate_fem(arm, q0, qd0, duration=duration, torque=torque, controller=controller, rate=rate, dt=dt,
                             sensor=sensor, torque_limit=torque_limit, integrator=(method, rtol, atol, substeps),
                             max_deflection=max_deflection, max_steps=max_steps, joint_limits=joint_limits,
                             progress=progress, max_memory=max_memory)
    x0 = np.concatenate([finite_vector("q0", q0, arm.nq),
                         np.zeros(arm.nq) if qd0 is None else finite_vector("qd0", qd0, arm.nq)])
    duration = positive("duration", duration)
    opts = _options(method, rtol, atol, substeps, max_deflection, max_steps)
    opts["joint_limits"] = bool(joint_limits)
    loop = _resolve_loop(arm, controller, rate, sensor, torque_limit)
    grid, rate, uff = _open_loop(arm, duration, dt, loop, torque, max_memory)
    started = time.perf_counter()
    if isinstance(loop.controller, StatefulControlLaw):
        loop.controller.reset()
    run, direct = _start(arm, grid, x0, uff, loop, opts)
    status = run.run_all() if direct else _sample_loop(run, grid, loop, progress)
    if not direct and run.kind != "bdf":
        run.kind = "loop"
    return _trajectory(arm, grid, run, status, time.perf_counter() - started, opts, rate, loop.umax)


def _fem_plant_type():
    """The FEMPlant class (its module imports Exudyn only when a system is built)."""
    try:
        from flexcontrol.model.fem import FEMPlant
    except ImportError:  # pragma: no cover - the module is part of the package
        return None
    return FEMPlant


def _simulate_fem(plant, q0, qd0, *, duration, torque, controller, rate, dt, sensor, torque_limit, integrator,
                  max_deflection, max_steps, joint_limits, progress, max_memory) -> Trajectory:
    """:func:`simulate` on a finite-element plant: the same loop resolution (controller protocol,
    rate, sensor, feedforward, torque limit, output grid), integrated by the plant's own
    generalized-alpha run; ``q``, ``qd`` are in the coordinates of ``plant.view``."""
    if integrator != ("dop853", 1e-8, 1e-10, 4):
        raise InputError("method", integrator[0], "does not apply to a finite-element plant (it integrates with "
                                                  "generalized-alpha at the plant's step; leave method, rtol, atol "
                                                  "and substeps at their defaults)")
    if max_steps != 10_000_000:
        raise InputError("max_steps", max_steps, "does not apply to a finite-element plant (fixed steps)")
    view = plant.view
    x0 = plant.initial_state(q0, qd0)
    duration = positive("duration", duration)
    loop = _resolve_loop(view, controller, rate, sensor, torque_limit)
    grid, rate, uff = _open_loop(view, duration, dt, loop, torque, max_memory)
    started = time.perf_counter()
    if isinstance(loop.controller, StatefulControlLaw):
        loop.controller.reset()
    out = plant.run(grid, x0, uff=uff, controller=loop.controller, sensor=loop.sensor, umax=loop.umax,
                    design=loop.design, joint_limits=bool(joint_limits),
                    max_deflection=positive("max_deflection", max_deflection), progress=progress)
    wall = time.perf_counter() - started
    info = dict(method="generalized-alpha", engine="exudyn", nsteps=out.stats["nsteps"], nfev=out.stats["nfev"],
                njac=out.stats["njac"], wall_time_s=wall, rate_hz=rate, model=plant.spec,
                view=f"exact:{plant.view_modes}", elements=plant.elements, step_s=out.stats["step"],
                spectral_radius=plant.spectral_radius, axial_rigidity_n=list(plant.axial_rigidities),
                torque_limit=None if loop.umax is None else [float(v) for v in loop.umax], t_fail=out.t_fail)
    nq = view.nq
    return Trajectory(t=out.t, q=out.x[:, :nq], qd=out.x[:, nq:], u=out.u, tip=out.tip, energy=out.energy,
                      success=out.status == "success", status=out.status, message=out.message, info=info,
                      names=view.state_names)


def _start(arm, grid, x0, uff, loop, opts):
    """The engine run, and whether it runs without Python between samples (open loop, or a
    linear state feedback computed in C: :class:`LinearStateFeedback`, or a controller whose
    ``affine_schedule`` gives its torques over the run as ``u_k = u0_k - K y_k``). A fixed-step run takes the plant's step
    (:func:`rk4_substeps`, recorded in ``opts``)."""
    if opts["method"] == "rk4":
        opts["substeps"] = rk4_substeps(arm, float(np.max(np.diff(grid))), opts["substeps"])
    if opts["method"] == "bdf":
        from flexcontrol.sim.bdf import BdfRun

        if arm.parameters.actuator1.current_bandwidth or arm.parameters.actuator2.current_bandwidth:
            raise InputError("method", "bdf", "does not model the drives' current loops (the arm has "
                             "current_bandwidth set); use dop853 or rk4")

        return BdfRun(arm, grid, x0, uff, loop.umax, opts), False
    c = loop.controller
    direct = c is None or (loop.sensor is None and (isinstance(c, LinearStateFeedback) or isinstance(c, AffineScheduledLaw)))
    if not direct and _linear_loop(arm, loop):
        run = engine_for(arm).start(grid, x0, uff, umax=loop.umax, method=opts["method"], rtol=opts["rtol"],
                                    atol=opts["atol"], substeps=opts["substeps"],
                                    max_deflection=opts["max_deflection"], max_steps=opts["max_steps"],
                                    joint_limits=opts["joint_limits"], tau0=_drive_start(arm, x0))
        run.set_linear_controller(_linear_spec(loop, grid, x0, 2 * arm.nq))
        return run, True
    gain, ufb, delay = None, None, 0
    if c is not None and direct:
        S = np.eye(2 * arm.nq) if loop.S is None else loop.S
        if isinstance(c, LinearStateFeedback):
            # u = u_ff - K (S x - x_ref) = (u_ff + K x_ref) - (K S) x
            K, u0 = c.gain, (c.u_ff + c.gain @ c.x_ref)[None, :]
        else:
            assert isinstance(c, AffineScheduledLaw)
            K, u0, delay = _affine_schedule(c, grid, S @ np.asarray(x0, dtype=float))
        if K.shape != (2, S.shape[0]):
            raise InputError("controller.gain", K.shape, f"must have shape (2, {S.shape[0]})")
        gain = K @ S
        if delay:       # the affine part is delayed with the feedback; the open-loop torque is not
            ufb = u0
        else:
            uff = np.broadcast_to(u0 + (0.0 if uff is None else uff), (len(grid) - 1, 2))
    run = engine_for(arm).start(grid, x0, uff, gain=gain, umax=loop.umax, method=opts["method"],
                                rtol=opts["rtol"], atol=opts["atol"], substeps=opts["substeps"],
                                max_deflection=opts["max_deflection"], max_steps=opts["max_steps"],
                                joint_limits=opts["joint_limits"], ufb=ufb, delay=delay, tau0=_drive_start(arm, x0))
    return run, direct


def _linear_loop(arm: Arm, loop: _Loop) -> bool:
    """True if the loop is a linear dynamic controller on a linear sensor (an LQG: both offer a
    ``linear_schedule``) and the compiled engine runs: its samples are then computed in C."""
    return (isinstance(loop.controller, LinearScheduledLaw) and isinstance(loop.sensor, LinearSensor)
            and engine_for(arm).compiled)


def _linear_spec(loop: _Loop, grid: np.ndarray, x0, nx: int) -> dict:
    """The controller's and the sensor's linear schedules over ``grid`` in the plant's state."""
    S = np.eye(nx) if loop.S is None else loop.S
    c, sensor = loop.controller, loop.sensor
    assert isinstance(c, LinearScheduledLaw) and isinstance(sensor, LinearSensor)   # by _linear_loop
    y0 = np.asarray(sensor(float(grid[0]), S @ np.asarray(x0, dtype=float)), dtype=float)
    spec = dict(c.linear_schedule(grid[:-1], y0))
    sens = sensor.linear_schedule(grid[:-1])
    Cq = np.asarray(sens["C"], dtype=float)
    Cy = np.hstack([Cq, np.zeros((Cq.shape[0], S.shape[0] - Cq.shape[1]))]) @ S
    spec.update(Cy=Cy, noise=sens["noise"], resolution=sens["resolution"])
    spec.setdefault("gain", np.ones(2))
    return spec


def _drive_start(arm: Arm, x0) -> np.ndarray | None:
    """The drives' torque at the start (for their current loops): the torques that hold the initial
    joint angles under gravity, else none (0)."""
    if arm.parameters.gravity == (0.0, 0.0) or not np.any(engine_for(arm).lag > 0.0):
        return None
    return np.asarray(arm.equilibrium(np.asarray(x0, dtype=float)[:2])[1], dtype=float)


def _affine_schedule(c: AffineScheduledLaw, grid: np.ndarray, y0: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """``(K, u0, delay)`` of a controller's ``affine_schedule`` (see :mod:`flexcontrol.sim.feedback`), checked."""
    out = c.affine_schedule(grid[:-1], y0)
    K, u0 = np.asarray(out[0], dtype=float), np.asarray(out[1], dtype=float)
    delay = out[2] if len(out) > 2 else 0
    if u0.shape != (len(grid) - 1, 2) or not np.all(np.isfinite(u0)):
        raise InputError("controller.affine_schedule", u0.shape, f"must give ({len(grid) - 1}, 2) finite torques")
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or not 0 <= delay < len(grid):
        raise InputError("controller.affine_schedule", delay, "must give a delay of 0 or more whole samples")
    return K, u0, int(delay)


def _sample_loop(run, grid, loop: _Loop, progress) -> int:
    """Evaluate the controller at each sample (in the design model's coordinates), then let the
    engine add feedforward, saturate, record the applied torque and integrate the interval."""
    st = run.begin()
    if st:
        return st
    X, U, ctl, sensor, S = run.X, run.U, loop.controller, loop.sensor, loop.S
    n = len(grid) - 1
    every = max(1, n // 200)
    times = grid.tolist()
    step = run.interval_function()
    ndarray = np.ndarray
    for k in range(n):
        if ctl is not None:
            try:
                y = X[k].copy() if S is None else S @ X[k]
                if sensor is not None:
                    y = sensor(times[k], y)
                uc = ctl(times[k], y)
            except Exception as err:  # the run ends here; the samples so far are kept
                run.raised = (times[k], err)
                return RAISED
            if type(uc) is not ndarray or uc.shape != (2,):
                uc = _two_torques(uc)  # a wrong answer is an interface error: InputError
            U[k] = uc
        st = step(k)
        if st:
            return st
        if progress is not None and k % every == 0:
            progress((k + 1) / n)
    if progress is not None:
        progress(1.0)
    return 0


def _two_torques(uc) -> np.ndarray:
    try:
        arr = np.asarray(uc, dtype=float)
    except (TypeError, ValueError):
        raise InputError("controller", type(uc).__name__, "must return two torques") from None
    if arr.shape != (2,):
        raise InputError("controller", arr.shape, "must return two torques")
    return arr


def _message(arm: Arm, status: int, out: dict, opts: dict) -> tuple[str, str]:
    name, what = STATUS[status]
    t = out["t_last"]
    if name == RunStatus.JOINT_LIMIT:
        th, lim = out["xfail"][:2], arm.parameters.limits
        return name, (f"{what} at t = {t:.6g} s: theta = ({th[0]:.4g}, {th[1]:.4g}) rad, ranges "
                      f"theta1 {list(lim.theta1)}, theta2 [{lim.theta2[0]:.4g}, {lim.theta2[1]:.4g}] rad")
    if name != RunStatus.MODEL_INVALID:
        return name, f"{what} at t = {t:.6g} s"
    xf = out["xfail"]
    q = xf[:arm.nq]
    w = np.abs(arm.tip_deflections(q))
    try:
        lam = float(np.linalg.eigvalsh(arm.mass_matrix(q))[0])
    except (np.linalg.LinAlgError, ValueError):
        lam = float("nan")
    lim = opts["max_deflection"] * np.array(arm.lengths)
    return name, (f"{what} at t = {t:.6g} s: tip deflections {w[0] * 1e3:.4g} mm (link 1), "
                  f"{w[1] * 1e3:.4g} mm (link 2) against a declared range of {lim[0] * 1e3:.4g} / "
                  f"{lim[1] * 1e3:.4g} mm, largest modal coordinate {np.max(np.abs(q[2:])) * 1e3:.4g} mm; "
                  f"smallest eigenvalue of B {lam:.3g} ({arm.model} model)")


def _trajectory(arm, grid, run, status, wall, opts, rate, umax) -> Trajectory:
    out = run.outcome()
    k = out["n_done"]
    X = run.X[:k]
    t = grid[:k].copy()
    if out["partial"]:
        t[-1] = out["t_last"]
    # u[j] acts from t[j]; the row of the last state holds the torque applied then
    nU = len(run.U)
    U = np.vstack([run.U[:min(k, nU)], run.U[nU - 1:nU] if k > nU else np.zeros((0, 2))])[:k]
    if status in (DriverCode.BAD_TORQUE, RAISED) or out["partial"]:  # the last state is inside the last interval: its torque
        U[-1] = U[-2] if k >= 2 else 0.0
    if status == 0:
        name, msg = RunStatus.SUCCESS.value, f"reached t = {t[-1]:.6g} s"
    elif status == RAISED:
        t_err, err = run.raised
        out["t_last"] = t_err
        text = " ".join(str(err).split()) or "no message"
        text = text if len(text) <= 200 else text[:197] + "..."
        name, msg = RunStatus.CONTROLLER_ERROR.value, f"the controller raised {type(err).__name__} at t = {t_err:.6g} s: {text}"
    else:
        name, msg = _message(arm, status, out, opts)
    q, qd = X[:, :arm.nq], X[:, arm.nq:]
    info = dict(method=opts["method"], engine=run.kind, nsteps=int(out["nsteps"]), nfev=int(out["nfev"]),
                nrejected=int(out["nrejected"]), wall_time_s=wall, rate_hz=rate, model=arm.model,
                torque_limit=None if umax is None else [float(v) for v in umax],
                t_fail=None if status == 0 else float(out["t_last"]))
    if opts["method"] == "rk4":
        info["substeps"] = int(opts["substeps"])
    return Trajectory(t=t, q=q, qd=qd, u=U, tip=arm.tip_position(q), energy=arm.energy(q, qd),
                      success=status == 0, status=name, message=msg, info=info, names=arm.state_names)
