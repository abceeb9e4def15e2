"""Simulation engine: the compiled driver (``driver.c``) on the arm's compiled model.

:func:`engine_for` returns an :class:`Engine` for an arm, built once per arm. The driver is
one C file shipped with the package, compiled once per machine through
:mod:`flexcontrol.model.native` (the one compile-and-load path); it reaches the model's
``ode`` and ``mass`` functions through their addresses in the arm's compiled library. Without
a C compiler a Python engine with the same interface (SciPy's DOP853, a Python RK4, numpy
checks) is used instead.

An engine starts a *run* (:meth:`Engine.start`) over an output grid; a run integrates one
interval at a time (:meth:`interval`, for controllers evaluated in Python between intervals)
or all of them (:meth:`run_all`, open loop or built-in linear feedback), and keeps the
states ``X``, the applied torques ``U`` and the failure information.
"""

from __future__ import annotations

import ctypes
from typing import Any
import weakref
from importlib import resources

import numpy as np

from flexcontrol.model.actuators import torque_lag_rates
from flexcontrol.model.native import load_library
from flexcontrol.model.validity import state_defect
from flexcontrol.sim.status import OUTCOME, DriverCode, defect_code, with_status_enum

__all__ = ["Engine", "engine_for", "STATUS", "MAX_STATES"]

#: Driver status codes -> (trajectory status, description) (:mod:`flexcontrol.sim.status`).
STATUS = {int(code): (status.value, what) for code, (status, what) in OUTCOME.items()}
#: Largest state dimension of the compiled driver (``FC_MAXX`` in driver.c).
MAX_STATES = 64

_D = ctypes.c_double
_VP = ctypes.c_void_p


class _Opts(ctypes.Structure):
    _fields_ = [("rtol", _D), ("atol", _D), ("h0", _D), ("hmax", _D), ("hmin", _D),
                ("max_steps", ctypes.c_long), ("nx", ctypes.c_int), ("nq", ctypes.c_int),
                ("n1", ctypes.c_int), ("method", ctypes.c_int), ("substeps", ctypes.c_int),
                ("defl_lim", _D * 2), ("phie", _D * MAX_STATES), ("ode", _VP), ("mass", _VP),
                ("joint_limits", ctypes.c_int), ("theta_lo", _D * 2), ("theta_hi", _D * 2),
                ("lag", _D * 2), ("params", _VP)]


class _Run(ctypes.Structure):
    _fields_ = [("o", _VP), ("n_out", ctypes.c_int), ("tgrid", _VP), ("X", _VP), ("U", _VP),
                ("uff", _VP), ("gain", _VP), ("xref", _VP), ("umax", _VP), ("h", _D),
                ("stats", ctypes.c_long * 3), ("t_last", _D), ("xfail", _D * MAX_STATES),
                ("n_done", ctypes.c_int), ("partial", ctypes.c_int), ("ufb", _VP), ("delay", ctypes.c_int),
                ("tau", _D * 2), ("tk", _D), ("lagged", ctypes.c_int), ("nc", ctypes.c_int), ("ny", ctypes.c_int),
                ("ldc_A", _VP), ("ldc_B", _VP), ("ldc_C", _VP), ("ldc_D", _VP), ("ldc_e", _VP), ("ldc_f", _VP),
                ("ldc_Cy", _VP), ("ldc_noise", _VP), ("ldc_res", _VP), ("ldc_ylin", _VP), ("ldc_g", _VP),
                ("ldc_xi", _VP), ("ldc_delay", ctypes.c_int), ("ldc_prev", _D * 2)]


_DRIVER: list = []


def _driver():
    """The compiled driver library (None without a compiler)."""
    if not _DRIVER:
        src = with_status_enum(resources.files("flexcontrol.sim").joinpath("driver.c").read_text())
        lib = load_library("fc_driver", src, ("fc_interval", "fc_simulate", "fc_begin"))
        if lib is not None:
            for name in ("fc_interval", "fc_simulate", "fc_begin"):
                getattr(lib, name).restype = ctypes.c_int
            lib.fc_interval.argtypes = [_VP, ctypes.c_int]
            lib.fc_simulate.argtypes = lib.fc_begin.argtypes = [_VP]
        _DRIVER.append(lib)
    return _DRIVER[0]


def _addr(a):
    return None if a is None else a.ctypes.data


class Engine:
    """Integrates an arm's ODE over an output grid with held torques (optionally with feedback).

    Use :meth:`start`; :attr:`compiled` tells whether the C driver is in use.
    """

    def __init__(self, arm):
        self.arm = arm
        self.nq = arm.nq
        self.nx = 2 * arm.nq
        self.n1 = arm.modes[0].n
        self.phie = np.concatenate([arm.modes[0].phi_e, arm.modes[1].phi_e])
        self.lengths = np.array(arm.lengths)
        lim = arm.parameters.limits
        self.theta_range = np.array([lim.theta1, lim.theta2], dtype=float)  # (2, [lo, hi]) rad
        self.lag = torque_lag_rates(arm.parameters)   # current loops, 1/s (flexcontrol.model.actuators)
        driver = _driver() if self.nx <= MAX_STATES else None
        self._native = arm._native if driver is not None else None
        self._driver = driver if self._native is not None else None
        self.compiled = self._driver is not None

    def start(self, tgrid, x0, uff=None, *, gain=None, xref=None, umax=None, method="dop853",
              rtol=1e-8, atol=1e-10, substeps=1, max_deflection=0.25, max_steps=10_000_000,
              joint_limits=False, ufb=None, delay=0, tau0=None):
        """A run over ``tgrid`` (s) from ``x0``; see the module docstring.

        ``uff`` (n - 1, 2) N m is added to the torque of each interval, ``gain`` (2, nx) and
        ``xref`` (n - 1, nx) give the feedback ``- gain (x(t_k) - xref_k)``, ``umax`` (2,) N m
        saturates. With ``delay`` d (samples) the feedback of interval k acts on the state of sample
        k - d, ``ufb`` (n - 1, 2) N m is its affine part (delayed with it), and the first d intervals
        have none. ``method``: "dop853" (``rtol``, ``atol``) or "rk4" (``substeps`` per interval).
        ``joint_limits``: end the run when a joint angle leaves the arm's declared range.
        ``tau0`` (2,) N m: the drives' torque at the start when they have a current loop (default 0).
        """
        opts = dict(method=method, rtol=rtol, atol=atol, substeps=substeps,
                    lim=max_deflection * self.lengths, max_steps=max_steps, joint_limits=bool(joint_limits))
        cls = _CRun if self.compiled else _PyRun
        run = cls(self, np.ascontiguousarray(tgrid, dtype=float), x0, uff, gain, xref, umax, opts)
        run.set_delay(ufb, delay)
        run.set_drive(np.zeros(2) if tau0 is None else tau0)
        return run


class _RunBase:
    def __init__(self, eng, tgrid, x0, uff, gain, xref, umax):
        n, nx = len(tgrid), eng.nx
        self.eng, self.tgrid, self.n = eng, tgrid, n
        self.X = np.zeros((n, nx))
        self.X[0] = x0
        self.U = np.zeros((max(n - 1, 0), 2))
        self.uff = None if uff is None else np.ascontiguousarray(uff, dtype=float).reshape(n - 1, 2)
        self.gain = None if gain is None else np.ascontiguousarray(gain, dtype=float).reshape(2, nx)
        self.xref = None if xref is None else np.ascontiguousarray(np.broadcast_to(xref, (n - 1, nx)), dtype=float)
        self.umax = None if umax is None else np.ascontiguousarray(umax, dtype=float).reshape(2)

    def set_delay(self, ufb, delay: int) -> None:
        """Delay the feedback by ``delay`` samples, with its affine part ``ufb`` (see :meth:`Engine.start`)."""
        self.delay = int(delay)
        self.ufb = None if ufb is None else np.ascontiguousarray(ufb, dtype=float).reshape(self.n - 1, 2)

    def set_drive(self, tau0) -> None:
        """The drives' joint torque at the start (N m, (2,)), for their current loops."""
        self.tau0 = np.array(tau0, dtype=float).reshape(2)
        self.tau = self.tau0.copy()
        self.lagged = bool(np.any(self.eng.lag > 0.0))

    def torque_at(self, u, t0, t):
        """Joint torque at ``t`` in the interval from ``t0`` whose held command is ``u`` (N m)."""
        if not self.lagged:
            return u
        a = self.eng.lag
        return u + (self.tau - u) * np.exp(-a * (t - t0))

    def begin(self) -> int:
        """Start the run: 0, or the status code of a run that cannot start."""
        raise NotImplementedError

    def interval(self, k: int) -> int:
        """Integrate sample interval ``k``: 0, or the status code that ends the run."""
        raise NotImplementedError

    def interval_function(self):
        return self.interval

    def run_all(self) -> int:
        st = self.begin()
        if st:
            return st
        for k in range(self.n - 1):
            st = self.interval(k)
            if st:
                return st
        return 0


class _CRun(_RunBase):
    def __init__(self, eng, tgrid, x0, uff, gain, xref, umax, opts):
        super().__init__(eng, tgrid, x0, uff, gain, xref, umax)
        o = self._o = _Opts()
        o.rtol, o.atol = opts["rtol"], opts["atol"]
        o.h0 = min(1e-3, float(np.min(np.diff(tgrid)))) if self.n > 1 else 1e-3
        o.hmax, o.hmin, o.max_steps = 1e300, 1e-14, int(opts["max_steps"])
        o.nx, o.nq, o.n1 = eng.nx, eng.nq, eng.n1
        o.method, o.substeps = {"dop853": 0, "rk4": 1}[opts["method"]], int(opts["substeps"])
        o.defl_lim[0], o.defl_lim[1] = (float(v) for v in opts["lim"])
        for i, v in enumerate(eng.phie):
            o.phie[i] = float(v)
        o.ode, o.mass = eng._native.address["ode"], eng._native.address["mass"]
        o.params = eng._native.params_address    # kept alive by the engine's bound model
        o.joint_limits = int(opts["joint_limits"])
        for i in range(2):
            o.theta_lo[i], o.theta_hi[i] = (float(v) for v in eng.theta_range[i])
        r = self._r = _Run()
        r.o, r.n_out, r.tgrid, r.X, r.U = ctypes.addressof(o), self.n, _addr(tgrid), _addr(self.X), _addr(self.U)
        r.uff, r.gain, r.xref, r.umax = _addr(self.uff), _addr(self.gain), _addr(self.xref), _addr(self.umax)
        r.h, r.n_done, r.t_last = o.h0, 1, float(tgrid[0])
        self._ptr = ctypes.addressof(r)
        self._interval = eng._driver.fc_interval
        self._fast = eng._driver["fc_interval"]  # own function object without argtypes (cheaper calls)
        self._fast.restype = ctypes.c_int
        self.kind = "compiled"

    def set_delay(self, ufb, delay: int) -> None:
        super().set_delay(ufb, delay)
        self._r.ufb, self._r.delay = _addr(self.ufb), self.delay

    def set_linear_controller(self, spec: dict) -> None:
        """Run a linear dynamic controller in C (see driver.c): ``spec`` holds ``A, B, C, D, e, f,
        xi0, ylin`` (:meth:`~flexcontrol.design.estimation.LQGController.linear_schedule`),
        ``Cy`` (ny, nx) on this run's state, ``noise`` (n - 1, ny) or None, ``resolution``,
        ``gain`` (2,) and ``delay`` (0 or 1)."""
        a: dict[str, Any] = {k: np.ascontiguousarray(spec[k], dtype=float)
                             for k in ("A", "B", "C", "D", "e", "f", "Cy", "ylin", "resolution", "gain")}
        a["xi"] = np.array(spec["xi0"], dtype=float)
        a["noise"] = None if spec.get("noise") is None else np.ascontiguousarray(spec["noise"], dtype=float)
        nc, ny = a["A"].shape[0], a["Cy"].shape[0]
        if max(nc, ny) > MAX_STATES or a["e"].shape != (self.n - 1, nc) or a["f"].shape != (self.n - 1, 2):
            raise ValueError("linear controller does not fit the run")
        self._ldc = a                                   # kept alive while the run exists
        r = self._r
        r.nc, r.ny = nc, ny
        for k in ("A", "B", "C", "D", "e", "f", "Cy", "noise", "ylin", "g", "xi"):
            src = {"g": "gain"}.get(k, k)
            setattr(r, f"ldc_{k}", _addr(a[src]))
        r.ldc_res = _addr(a["resolution"])
        r.ldc_delay = int(spec.get("delay", 0))
        r.ldc_prev[0] = r.ldc_prev[1] = 0.0

    def set_drive(self, tau0) -> None:
        super().set_drive(tau0)
        for j in range(2):
            self._o.lag[j], self._r.tau[j] = float(self.eng.lag[j]), float(self.tau0[j])
        self._r.lagged = int(self.lagged)

    def begin(self) -> int:
        return self.eng._driver.fc_begin(self._ptr)

    def interval(self, k: int) -> int:
        return self._interval(self._ptr, k)

    def interval_function(self):
        """``step(k) -> status``: :meth:`interval` with its C arguments bound (no method lookup)."""
        import functools

        return functools.partial(self._fast, ctypes.c_void_p(self._ptr))

    def run_all(self) -> int:
        return self.eng._driver.fc_simulate(self._ptr)

    def outcome(self) -> dict:
        r = self._r
        return dict(n_done=r.n_done, partial=bool(r.partial), t_last=r.t_last,
                    xfail=np.array(r.xfail[: self.eng.nx]), nsteps=r.stats[0], nfev=r.stats[1],
                    nrejected=r.stats[2])


class _PyRun(_RunBase):
    """The same run in Python (no C compiler): SciPy's DOP853 or RK4 per interval."""

    def __init__(self, eng, tgrid, x0, uff, gain, xref, umax, opts):
        super().__init__(eng, tgrid, x0, uff, gain, xref, umax)
        self.opts = opts
        self.kind = "python"
        self.n_done, self.t_last, self.xfail = 1, float(tgrid[0]), np.array(x0, dtype=float)
        self.stats = [0, 0, 0]
        arm = eng.arm
        f = arm.casadi_function("ode")
        self._f = lambda xv, uv: np.asarray(f(xv, uv)).ravel()
        self._mass = arm.mass_matrix

    def _check(self, x) -> int:
        e = self.eng
        if not np.all(np.isfinite(x)):
            return int(DriverCode.NONFINITE)
        return defect_code(state_defect(e.arm, x[:e.nq], self.opts["lim"], joint_limits=self.opts["joint_limits"]))

    def _torque(self, k, x):
        u = self.U[k] + (0.0 if self.uff is None else self.uff[k])
        kk = k - self.delay
        if self.gain is not None and kk >= 0:
            xs = self.X[kk] if self.delay else x
            u = u + (0.0 if self.ufb is None else self.ufb[kk]) - self.gain @ (xs - (0.0 if self.xref is None else self.xref[kk]))
        if not np.all(np.isfinite(u)):
            return None
        return u if self.umax is None else np.clip(u, -self.umax, self.umax)

    def interval(self, k: int) -> int:
        from scipy.integrate import solve_ivp

        from flexcontrol.sim.discretize import rk4

        x = self.X[k]
        u = self._torque(k, x)
        if u is None:
            return 7
        self.U[k] = u
        t0, t1 = self.tgrid[k], self.tgrid[k + 1]
        if self.opts["method"] == "rk4" and not self.lagged:
            xn = rk4(self._f, x, u, t1 - t0, self.opts["substeps"])
            self.stats[0] += self.opts["substeps"]
        elif self.opts["method"] == "rk4":
            xn = self._rk4_lagged(x, u, t0, t1)
        else:
            sol = solve_ivp(lambda t, y: self._f(y, self.torque_at(u, t0, t)), (t0, t1), x, method="DOP853",
                            rtol=self.opts["rtol"], atol=self.opts["atol"])
            self.stats[0] += len(sol.t) - 1
            self.stats[1] += sol.nfev
            if not sol.success:
                self.t_last, self.xfail = float(t0), np.array(sol.y[:, -1])
                return 6 if self._check(self.xfail) == 6 else 4
            xn = sol.y[:, -1]
        st = self._check(xn)
        if st:
            self.xfail, self.t_last = np.array(xn), float(t0)
            return st
        self.X[k + 1] = xn
        self.n_done = k + 2
        self.tau = self.torque_at(u, t0, t1)
        return 0

    def _rk4_lagged(self, x, u, t0, t1):
        """RK4 substeps with the drives' torque evaluated at each stage time."""
        m = self.opts["substeps"]
        h = (t1 - t0) / m
        for i in range(m):
            t = t0 + i * h
            k1 = self._f(x, self.torque_at(u, t0, t))
            k2 = self._f(x + 0.5 * h * k1, self.torque_at(u, t0, t + 0.5 * h))
            k3 = self._f(x + 0.5 * h * k2, self.torque_at(u, t0, t + 0.5 * h))
            k4 = self._f(x + h * k3, self.torque_at(u, t0, t + h))
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.stats[0] += m
        return x

    def begin(self) -> int:
        st = self._check(self.X[0])
        if st:
            self.xfail = self.X[0].copy()
        return st

    def outcome(self) -> dict:
        return dict(n_done=self.n_done, partial=False, t_last=self.t_last, xfail=self.xfail,
                    nsteps=self.stats[0], nfev=self.stats[1], nrejected=self.stats[2])


_ENGINES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def engine_for(arm) -> Engine:
    """The (cached) engine of ``arm``."""
    eng = _ENGINES.get(arm)
    if eng is None:
        eng = Engine(arm)
        _ENGINES[arm] = eng
    return eng
