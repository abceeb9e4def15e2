"""The nonlinear simulator.

:func:`simulate` integrates the arm from an initial state under an open-loop torque profile,
a sampled-data controller (zero-order hold at ``rate``), or both (feedforward + feedback), with
torque saturation. Integration is compiled (see :mod:`flexcontrol.sim.engine`):

* ``"dop853"`` (default): adaptive Dormand-Prince 8(5,3), tolerances ``rtol``/``atol``;
* ``"rk4"``: fixed-step classical Runge-Kutta with ``substeps`` steps per sample;
* ``"bdf"``: stiff-capable variable-order BDF (SUNDIALS CVODES through CasADi), for models with
  many or heavily damped modes.

A run that diverges, or whose deflections leave the model's validity region, stops there and
returns the trajectory up to that time with ``success=False`` and a status; no NaN is returned.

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
from typing import Callable

import numpy as np

from flexcontrol.sim.feedback import LinearStateFeedback
from flexcontrol.sim.engine import STATUS_MESSAGES, engine_for
from flexcontrol.errors import InputError
from flexcontrol.model.arm import DEFAULT_MAX_DEFLECTION, Arm
from flexcontrol.sim.profiles import TorqueProfile
from flexcontrol.sim.trajectory import Trajectory

__all__ = ["simulate", "METHODS"]

#: Integrators by name.
METHODS = ("dop853", "rk4", "bdf")

_STATUS = {0: "success", 1: "non-finite", 2: "deflection-limit", 3: "max-steps", 4: "step-size", 5: "model-error"}


def _positive(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise InputError(name, v, "must be a finite number > 0")
    return float(v)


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


def simulate(
    arm: Arm,
    q0,
    qd0=None,
    *,
    duration: float,
    torque=None,
    controller=None,
    rate: float | None = None,
    dt: float | None = None,
    sensor: Callable | None = None,
    torque_limit=None,
    method: str = "dop853",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    substeps: int = 4,
    max_deflection: float = DEFAULT_MAX_DEFLECTION,
    max_steps: int = 10_000_000,
    progress: Callable[[float], None] | None = None,
) -> Trajectory:
    """Simulate the nonlinear arm.

    Parameters
    ----------
    arm : Arm
        The arm model.
    q0 : array_like, shape (nq,)
        Initial coordinates (rad, m).
    qd0 : array_like, shape (nq,), optional
        Initial rates (rad/s, m/s); default zero.
    duration : float
        Simulated time, s (> 0).
    torque : str, TorqueProfile, callable or array_like, optional
        Open-loop torque (N m): a profile (see :mod:`flexcontrol.sim.profiles`), a function ``u(t)``
        (sampled on the grid and held), or two constant torques. Added to the controller's output.
    controller : callable, optional
        ``u = controller(t, y)``, sampled at ``rate`` and held. A :class:`LinearStateFeedback`
        without a sensor runs in compiled code.
    rate : float, optional
        Controller sample rate, Hz (default 1000 with a controller).
    dt : float, optional
        Output step without a controller, s (default 1e-3). Profile breakpoints are added to
        the grid so that torque jumps are integrated exactly.
    sensor : callable, optional
        ``y = sensor(t, x)``: what the controller sees (default: the full state x = (q, qd)).
    torque_limit : array_like or False, optional
        Saturation |u_i| <= limit_i, N m. Default: the arm's ``limits.torque`` (if any); False
        disables saturation.
    method : {"dop853", "rk4", "bdf"}
        Integrator (see module docstring).
    rtol, atol : float
        Tolerances of the adaptive integrators.
    substeps : int
        RK4 steps per output interval.
    max_deflection : float
        Validity limit: tip deflection of each link over its length.
    max_steps : int
        Step budget of the adaptive integrators.
    progress : callable, optional
        Called with the fraction done (0..1) from the sample loop.

    Returns
    -------
    Trajectory
        ``t, q, qd, u, tip, energy`` and ``success, status, message, info``.
    """
    if not isinstance(arm, Arm):
        raise InputError("arm", type(arm).__name__, "must be an Arm")
    nq = arm.nq
    q0 = np.asarray(q0, dtype=float).ravel()
    if q0.shape != (nq,) or not np.all(np.isfinite(q0)):
        raise InputError("q0", q0.tolist(), f"must be {nq} finite numbers")
    qd0 = np.zeros(nq) if qd0 is None else np.asarray(qd0, dtype=float).ravel()
    if qd0.shape != (nq,) or not np.all(np.isfinite(qd0)):
        raise InputError("qd0", qd0.tolist(), f"must be {nq} finite numbers")
    duration = _positive("duration", duration)
    if method not in METHODS:
        raise InputError("method", method, f"is not an integrator (known: {', '.join(METHODS)})")
    rtol = _positive("rtol", rtol)
    atol = _positive("atol", atol)
    max_deflection = _positive("max_deflection", max_deflection)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise InputError("substeps", substeps, "must be an integer >= 1")
    if torque_limit is None:
        umax = None if arm.parameters.limits.torque is None else np.array(arm.parameters.limits.torque)
    elif torque_limit is False:
        umax = None
    else:
        umax = np.broadcast_to(np.asarray(torque_limit, dtype=float), (2,)).copy()
        if not np.all(np.isfinite(umax)) or np.any(umax <= 0):
            raise InputError("torque_limit", torque_limit, "must be positive torques in N m")
    tfun, breaks = _torque_fn(torque)
    x0 = np.concatenate([q0, qd0])

    if controller is None:
        if rate is not None:
            raise InputError("rate", rate, "needs a controller")
        step = 1e-3 if dt is None else _positive("dt", dt)
        n = max(1, int(round(duration / step)))
        grid = np.linspace(0.0, duration, n + 1)
        extra = [b for b in breaks if 0.0 < b < duration]
        if extra:
            grid = np.unique(np.concatenate([grid, extra]))
    else:
        if not callable(controller):
            raise InputError("controller", controller, "must be callable as u = controller(t, y)")
        if dt is not None:
            raise InputError("dt", dt, "is set by the controller rate (give rate instead)")
        rate = 1000.0 if rate is None else _positive("rate", rate)
        f_max = arm.highest_frequency_hz
        if rate < 2.0 * f_max:
            import warnings

            from flexcontrol.errors import FlexcontrolWarning

            warnings.warn(f"rate = {rate:g} Hz cannot resolve the highest modelled mode ({f_max:.4g} Hz; "
                          f"Nyquist rate {2 * f_max:.4g} Hz)", FlexcontrolWarning, stacklevel=2)
        n = max(1, int(round(duration * rate)))
        grid = np.arange(n + 1) / rate
    if sensor is not None and not callable(sensor):
        raise InputError("sensor", sensor, "must be callable as y = sensor(t, x)")
    uff = None if tfun is None else np.asarray(tfun(grid[:-1]), dtype=float).reshape(len(grid) - 1, 2)
    if uff is not None and not np.all(np.isfinite(uff)):
        raise InputError("torque", "u(t)", "returned non-finite torques")

    engine = engine_for(arm)
    opts = dict(rtol=rtol, atol=atol, substeps=substeps, max_deflection=max_deflection, max_steps=max_steps)
    started = time.perf_counter()
    if hasattr(controller, "reset"):
        controller.reset()
    if method == "bdf":
        with _SigintFlag() as flag:
            res = _run_loop(_bdf_step(arm, opts, flag), grid, x0, uff, controller, sensor, umax, progress, "bdf")
    elif controller is None or (isinstance(controller, LinearStateFeedback) and sensor is None):
        gain = xref = None
        if controller is not None:
            if controller.gain.shape != (2, 2 * nq):
                raise InputError("controller.gain", controller.gain.shape, f"must have shape (2, {2 * nq})")
            gain, xref = controller.gain, controller.x_ref
            uff = controller.u_ff[None, :] + (0.0 if uff is None else uff)
            uff = np.broadcast_to(uff, (len(grid) - 1, 2))
        res = engine.run(grid, x0, uff, gain=gain, xref=xref, umax=umax, method=method, **opts)
        res["kind"] = "compiled" if engine.compiled else "python"
    else:
        res = _run_loop(_engine_step(engine, method, opts), grid, x0, uff, controller, sensor, umax, progress, "loop")
    wall = time.perf_counter() - started
    return _trajectory(arm, grid, res, wall, method, rate, umax)


def _run_loop(step, grid, x0, uff, controller, sensor, umax, progress, kind):
    """Sample loop: evaluate the controller (if any) at each sample, hold the torque, and
    integrate one interval with ``step(x, u, t0, t1) -> dict(status, x, t_fail, nsteps, ...)``."""
    n = len(grid)
    X = np.empty((n, len(x0)))
    U = np.empty((n - 1, 2))
    X[0] = x0
    x = x0
    nsteps = nfev = nrej = 0
    status, t_fail, k_done = 0, float(grid[-1]), n
    every = max(1, (n - 1) // 200)
    for k in range(n - 1):
        t = float(grid[k])
        u = np.zeros(2) if uff is None else uff[k].copy()
        if controller is not None:
            y = x if sensor is None else sensor(t, x.copy())
            uc = np.asarray(controller(t, y), dtype=float).reshape(-1)
            if uc.shape != (2,):
                raise InputError("controller", uc.shape, "must return two torques")
            u = u + uc
        if not np.all(np.isfinite(u)):
            status, t_fail, k_done = -1, t, k + 1
            break
        if umax is not None:
            u = np.clip(u, -umax, umax)
        U[k] = u
        r = step(x, u, t, float(grid[k + 1]))
        nsteps += r["nsteps"]
        nfev += r["nfev"]
        nrej += r["nrejected"]
        if r["status"]:
            status, t_fail, k_done = r["status"], r["t_fail"], k + 1
            break
        x = r["x"][-1]
        X[k + 1] = x
        if progress is not None and k % every == 0:
            progress((k + 1) / (n - 1))
    if progress is not None:
        progress(1.0)
    return dict(x=X[:k_done], u=U[:k_done] if status else U, status=status, t_fail=t_fail,
                nsteps=nsteps, nfev=nfev, nrejected=nrej, kind=kind)


def _engine_step(engine, method, opts):
    def step(x, u, t0, t1):
        return engine.run(np.array([t0, t1]), x, u[None, :], method=method, **opts)

    return step


class _SigintFlag:
    """Record SIGINT while native solvers run (CasADi turns it into a solver failure), and
    re-raise it as KeyboardInterrupt once control is back in Python."""

    def __enter__(self):
        import signal
        import threading

        self.hit = False
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.getsignal(signal.SIGINT)
            signal.signal(signal.SIGINT, self._handler)
        return self

    def _handler(self, signum, frame):
        self.hit = True

    def check(self):
        if self.hit:
            raise KeyboardInterrupt

    def __exit__(self, *exc):
        import signal

        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        if self.hit and exc[0] is None:
            raise KeyboardInterrupt
        return False


def _bdf_step(arm, opts, flag):
    """One interval of SUNDIALS CVODES (BDF) through CasADi, with the simulator's checks."""
    import casadi as ca

    f = arm.casadi_function("ode")
    nx = 2 * arm.nq
    xs = ca.SX.sym("x", nx)
    ps = ca.SX.sym("p", 3)  # u1, u2, interval length
    dae = {"x": xs, "p": ps, "ode": ps[2] * f(xs, ps[:2])}
    F = ca.integrator("fc_bdf", "cvodes", dae, 0.0, 1.0,
                      {"abstol": opts["atol"], "reltol": opts["rtol"], "linear_multistep_method": "bdf",
                       "max_num_steps": 100000, "disable_internal_warnings": True})
    phie = np.concatenate([arm.modes[0].phi_e, arm.modes[1].phi_e])
    n1 = arm.modes[0].n
    lim = opts["max_deflection"] * np.array(arm.lengths)

    def step(x, u, t0, t1):
        try:
            xn = np.asarray(F(x0=x, p=np.r_[u, t1 - t0])["xf"]).ravel()
        except RuntimeError:
            xn = np.full(nx, np.nan)
        flag.check()
        st = 0
        if not F.stats().get("success", True) or not np.all(np.isfinite(xn)):
            st = 1
        elif np.any(np.abs([phie[:n1] @ xn[2:2 + n1], phie[n1:] @ xn[2 + n1:arm.nq]]) > lim):
            st = 2
        return dict(status=st, x=xn[None, :], t_fail=t1, nsteps=0, nfev=0, nrejected=0)

    return step


def _trajectory(arm, grid, res, wall, method, rate, umax) -> Trajectory:
    nq = arm.nq
    X = res["x"]
    k = len(X)
    t = grid[:k]
    U = np.asarray(res["u"], dtype=float).reshape(-1, 2)[: max(k - 1, 0)]
    U = np.vstack([U, U[-1:] if len(U) else np.zeros((1, 2))])[:k]
    q, qd = X[:, :nq], X[:, nq:]
    status = res["status"]
    if status == 0:
        name, msg = "success", f"reached t = {t[-1]:.6g} s"
    elif status == -1:
        name, msg = "controller-error", f"controller returned a non-finite torque at t = {res['t_fail']:.6g} s"
    else:
        name = _STATUS[status]
        msg = f"{STATUS_MESSAGES[status]} at t = {res['t_fail']:.6g} s"
    info = dict(method=method, engine=res.get("kind", ""), nsteps=res["nsteps"], nfev=res["nfev"],
                nrejected=res["nrejected"], wall_time_s=wall, rate_hz=rate,
                torque_limit=None if umax is None else [float(v) for v in umax],
                t_fail=None if status == 0 else float(res["t_fail"]))
    return Trajectory(t=t, q=q, qd=qd, u=U, tip=arm.tip_position(q), energy=arm.energy(q, qd),
                      success=status == 0, status=name, message=msg, info=info, names=arm.state_names)
