"""Compiled simulation engine: model ODE + integrator driver in one C library.

:func:`engine_for` returns an :class:`Engine` for an arm, built once per arm (and cached on disk
across runs, see :mod:`flexcontrol.sim.native`). Without a C compiler a pure-Python engine with the
same interface and the same integrators (SciPy's DOP853, a Python RK4) is used instead.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
import weakref
from pathlib import Path

import numpy as np

from flexcontrol.sim.driver import STATUS_MESSAGES, driver_source
from flexcontrol.sim.native import cache_dir, compiler_available

__all__ = ["Engine", "engine_for", "STATUS_MESSAGES"]


class _Opts(ctypes.Structure):
    pass


def _opts_type(nq: int):
    class Opts(ctypes.Structure):
        _fields_ = [
            ("rtol", ctypes.c_double), ("atol", ctypes.c_double), ("h0", ctypes.c_double),
            ("hmax", ctypes.c_double), ("hmin", ctypes.c_double), ("max_steps", ctypes.c_long),
            ("method", ctypes.c_int), ("substeps", ctypes.c_int), ("n1", ctypes.c_int),
            ("defl_lim", ctypes.c_double * 2), ("phie", ctypes.c_double * nq),
        ]

    return Opts


_P = ctypes.POINTER(ctypes.c_double)


def _ptr(a):
    return None if a is None else a.ctypes.data_as(_P)


class Engine:
    """Integrates an arm's ODE over an output grid with held torques (optionally with feedback).

    Use :meth:`run`; :attr:`compiled` tells whether the C library is in use.
    """

    def __init__(self, arm):
        import casadi as ca

        self.nq = arm.nq
        self.nx = 2 * arm.nq
        self.n1 = arm.modes[0].n
        self.phie = np.concatenate([arm.modes[0].phi_e, arm.modes[1].phi_e])
        self.lengths = np.array(arm.lengths)
        ode = arm.casadi_function("ode")
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", 2)
        self._ode = ca.Function("fc_ode", [x, u], [ca.densify(ode(x, u))], ["x", "u"], ["xdot"])
        self._lib = None
        self.compiled = False
        if compiler_available():
            try:
                self._lib = self._build()
                self.compiled = True
            except (OSError, subprocess.SubprocessError) as err:
                warnings.warn(f"compiling the simulator failed ({err}); using the Python engine",
                              RuntimeWarning, stacklevel=2)

    # ------------------------------------------------------------------ build
    def _build(self):
        import casadi as ca

        f = self._ode
        with tempfile.TemporaryDirectory() as tmp:
            cg = ca.CodeGenerator("fc_model.c", {"with_header": False})
            cg.add(f)
            cg.generate(tmp + os.sep)
            src = Path(tmp, "fc_model.c").read_text()
            src += driver_source("fc_ode", self.nx, 2, f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w())
            cc = compiler_available()
            key = hashlib.sha256((src + str(cc)).encode()).hexdigest()[:24]
            out = cache_dir()
            lib = out / f"fc_engine_{key}.so"
            if not lib.exists():
                out.mkdir(parents=True, exist_ok=True)
                c_file = Path(tmp, "engine.c")
                c_file.write_text(src)
                tmp_lib = Path(tmp, "engine.so")
                subprocess.run([cc, "-O3", "-shared", "-fPIC", "-o", str(tmp_lib), str(c_file), "-lm"],
                               check=True, capture_output=True, timeout=600)
                fd, staged = tempfile.mkstemp(dir=out, suffix=".so.tmp")
                os.close(fd)
                shutil.copyfile(tmp_lib, staged)
                os.replace(staged, lib)
        dll = ctypes.CDLL(str(lib))
        fn = dll.fc_simulate
        fn.restype = ctypes.c_int
        self._Opts = _opts_type(self.nq)
        fn.argtypes = [ctypes.c_int, _P, _P, _P, _P, _P, _P, ctypes.POINTER(self._Opts), _P, _P,
                       ctypes.POINTER(ctypes.c_long), _P, ctypes.POINTER(ctypes.c_int)]
        dll.fc_ode_batch.restype = ctypes.c_int
        dll.fc_ode_batch.argtypes = [ctypes.c_int, _P, _P, _P]
        return dll

    def forward_dynamics(self, q, qd, u) -> np.ndarray:
        """Compiled accelerations qdd(q, qd, u) for one state or a batch along the leading axis.

        Same equations as :meth:`flexcontrol.model.arm.Arm.forward_dynamics` (explicit model,
        unrolled Cholesky solve), evaluated in C; non-finite results mean B(q) was not positive
        definite. Falls back to CasADi's virtual machine without a compiler.
        """
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        qq = np.atleast_2d(q)
        n = qq.shape[0]
        x = np.empty((n, self.nx))
        x[:, : self.nq] = qq
        x[:, self.nq:] = np.atleast_2d(np.asarray(qd, dtype=float))
        uu = np.ascontiguousarray(np.broadcast_to(np.asarray(u, dtype=float), (n, 2)))
        if self._lib is None:
            out = np.asarray(self._ode.map(n)(x.T, uu.T)).T
        else:
            out = np.empty((n, self.nx))
            if self._lib.fc_ode_batch(n, _ptr(x), _ptr(uu), _ptr(out)):
                raise RuntimeError("model evaluation failed")
        acc = out[:, self.nq:]
        return acc[0] if single else acc

    # ------------------------------------------------------------------ run
    def run(self, tgrid, x0, uff=None, *, gain=None, xref=None, umax=None, method="dop853",
            rtol=1e-8, atol=1e-10, substeps=1, max_deflection=0.25, max_steps=10_000_000,
            h0=None, hmax=np.inf):
        """Integrate over ``tgrid`` (s).

        Parameters
        ----------
        tgrid : ndarray, shape (n,)
            Increasing output times, s.
        x0 : ndarray, shape (nx,)
            Initial state (q, qd).
        uff : ndarray, shape (n - 1, 2), optional
            Held feedforward torque on each interval, N m.
        gain : ndarray, shape (2, nx), optional
            State-feedback gain: u = uff - gain (x - xref), N m per state unit.
        xref : ndarray, shape (n - 1, nx), optional
            Reference state per interval for the feedback.
        umax : ndarray, shape (2,), optional
            Saturation limits, N m.
        method : {"dop853", "rk4"}
            Adaptive DOP853 (``rtol``, ``atol``) or fixed-step RK4 (``substeps`` per interval).

        Returns
        -------
        dict
            ``x`` (n_done, nx), ``u`` (n_done - 1, 2), ``status``, ``t_fail``, ``nsteps``, ``nfev``,
            ``nrejected``.
        """
        tgrid = np.ascontiguousarray(tgrid, dtype=float)
        n = len(tgrid)
        x0 = np.ascontiguousarray(x0, dtype=float)
        uff = None if uff is None else np.ascontiguousarray(uff, dtype=float).reshape(n - 1, 2)
        gain = None if gain is None else np.ascontiguousarray(gain, dtype=float).reshape(2, self.nx)
        xref = None if xref is None else np.ascontiguousarray(np.broadcast_to(xref, (n - 1, self.nx)), dtype=float)
        umax = None if umax is None else np.ascontiguousarray(umax, dtype=float).reshape(2)
        if h0 is None:
            h0 = min(1e-3, float(np.min(np.diff(tgrid)))) if n > 1 else 1e-3
        lim = max_deflection * self.lengths
        if self._lib is None:
            return self._run_python(tgrid, x0, uff, gain, xref, umax, method, rtol, atol, substeps, lim, max_steps)
        X = np.zeros((n, self.nx))
        U = np.zeros((max(n - 1, 0), 2))
        stats = (ctypes.c_long * 3)()
        tfail = ctypes.c_double(0.0)
        ndone = ctypes.c_int(0)
        o = self._Opts()
        o.rtol, o.atol, o.h0 = rtol, atol, h0
        o.hmax = float(hmax) if np.isfinite(hmax) else 1e300
        o.hmin = 1e-14
        o.max_steps = int(max_steps)
        o.method = {"dop853": 0, "rk4": 1}[method]
        o.substeps = int(substeps)
        o.n1 = self.n1
        o.defl_lim[0], o.defl_lim[1] = float(lim[0]), float(lim[1])
        for i, v in enumerate(self.phie):
            o.phie[i] = float(v)
        st = self._lib.fc_simulate(n, _ptr(tgrid), _ptr(x0), _ptr(uff), _ptr(gain), _ptr(xref), _ptr(umax),
                                   ctypes.byref(o), _ptr(X), _ptr(U), stats, ctypes.byref(tfail), ctypes.byref(ndone))
        k = ndone.value
        return dict(x=X[:k], u=U[: max(k - 1, 0)] if st == 0 else U[:k], status=int(st), t_fail=float(tfail.value),
                    nsteps=int(stats[0]), nfev=int(stats[1]), nrejected=int(stats[2]))

    # ------------------------------------------------------------------ fallback
    def _run_python(self, tgrid, x0, uff, gain, xref, umax, method, rtol, atol, substeps, lim, max_steps):
        from scipy.integrate import solve_ivp

        f = self._ode
        n = len(tgrid)
        X = [x0.copy()]
        U = []
        x = x0.copy()
        nfev = nsteps = 0

        def check(xv):
            if not np.all(np.isfinite(xv)):
                return 1
            w1 = self.phie[: self.n1] @ xv[2:2 + self.n1]
            w2 = self.phie[self.n1:] @ xv[2 + self.n1:self.nq]
            return 2 if (abs(w1) > lim[0] or abs(w2) > lim[1]) else 0

        st = check(x)
        if st:
            return dict(x=np.array(X), u=np.zeros((0, 2)), status=st, t_fail=float(tgrid[0]), nsteps=0, nfev=0, nrejected=0)
        for k in range(n - 1):
            u = np.zeros(2) if uff is None else uff[k].copy()
            if gain is not None:
                u = u - gain @ (x - (0.0 if xref is None else xref[k]))
            if umax is not None:
                u = np.clip(u, -umax, umax)
            U.append(u)
            t0, t1 = tgrid[k], tgrid[k + 1]
            if method == "rk4":
                from flexcontrol.sim.discretize import rk4

                x = rk4(lambda xv, uv: np.asarray(f(xv, uv)).ravel(), x, u, t1 - t0, substeps)
                nfev += 4 * substeps
                nsteps += substeps
            else:
                sol = solve_ivp(lambda t, y: np.asarray(f(y, u)).ravel(), (t0, t1), x, method="DOP853",
                                rtol=rtol, atol=atol)
                nfev += sol.nfev
                nsteps += len(sol.t) - 1
                if not sol.success:
                    return dict(x=np.array(X), u=np.array(U), status=4, t_fail=float(t0), nsteps=nsteps, nfev=nfev, nrejected=0)
                x = sol.y[:, -1]
            st = check(x)
            if st:
                return dict(x=np.array(X), u=np.array(U), status=st, t_fail=float(t1), nsteps=nsteps, nfev=nfev, nrejected=0)
            X.append(x.copy())
        return dict(x=np.array(X), u=np.array(U).reshape(-1, 2), status=0, t_fail=float(tgrid[-1]),
                    nsteps=nsteps, nfev=nfev, nrejected=0)


_ENGINES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def engine_for(arm) -> Engine:
    """The (cached) engine of ``arm``."""
    eng = _ENGINES.get(arm)
    if eng is None:
        eng = Engine(arm)
        _ENGINES[arm] = eng
    return eng
