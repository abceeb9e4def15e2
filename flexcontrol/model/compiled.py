"""The arm's model functions compiled to C and called through ctypes.

One library per model (built once, cached on disk by :mod:`flexcontrol.model.native`) exports,
for each CasADi function ``NAME`` of the model (``fd``, ``ode``, ``mass``, ``bias``), a plain
entry point ``int fc_NAME(const double*..., double* out)`` (work arrays on the stack, so it is
re-entrant) and a batched ``int fc_NAME_batch(int n, ...)`` over row-major arrays. A
single-state call costs about a microsecond plus the numpy argument handling, against about a
hundred for CasADi's generic call path. The simulator's compiled driver calls ``fc_ode`` and
``fc_mass`` through their addresses.

Every entry point takes, after its own inputs, the model's parameter vector ``p`` (shared by the
states of a batch). A *parametric* library (``n_params > 0``: the arm's numbers are inputs, not
constants of the code) serves every arm of its structure: :class:`BoundModel` pairs it with one
arm's vector, so that a new arm of the same structure (an identification candidate, a drawn
plant) costs no compilation. A library of one arm has an empty ``p``.
"""

from __future__ import annotations

import ctypes
import threading
from collections import OrderedDict

import numpy as np

from flexcontrol.model.native import casadi_source, load_library

__all__ = ["CompiledModel", "BoundModel", "compiled_model", "MAX_MODELS"]

_P = ctypes.c_void_p
#: Compiled models kept per process (least recently used beyond this are dropped).
MAX_MODELS = 64
_MODELS: "OrderedDict[object, CompiledModel | None]" = OrderedDict()
_MODELS_LOCK = threading.Lock()


def _wrapper(f, cname: str) -> str:
    """C entry points ``fc_<cname>`` and ``fc_<cname>_batch`` for CasADi function ``f`` (its last
    input, the parameters, is shared by a batch)."""
    n_in = f.n_in()
    ins = ", ".join(f"const double* a{i}" for i in range(n_in))
    set_in = " ".join(f"arg[{i}] = a{i};" for i in range(n_in))
    body = (f"  const casadi_real* arg[{max(f.sz_arg(), 1)}]; casadi_real* res[{max(f.sz_res(), 1)}];\n"
            f"  casadi_int iw[{f.sz_iw() + 1}]; casadi_real w[{f.sz_w() + 1}];\n")
    single = (f"int fc_{cname}({ins}, double* r0) {{\n{body}  {set_in} res[0] = r0;\n"
              f"  return {f.name()}(arg, res, iw, w, 0);\n}}\n")
    strides = [f.nnz_in(i) for i in range(n_in - 1)] + [0]
    set_b = " ".join(f"arg[{i}] = a{i} + (long)k * {s};" for i, s in enumerate(strides))
    batch = (f"int fc_{cname}_batch(int n, {ins}, double* r0) {{\n{body}  int k;\n"
             f"  for (k = 0; k < n; ++k) {{\n    {set_b} res[0] = r0 + (long)k * {f.nnz_out(0)};\n"
             f"    if ({f.name()}(arg, res, iw, w, 0)) return 1;\n  }}\n  return 0;\n}}\n")
    return single + batch


class CompiledModel:
    """ctypes access to a model's compiled ``fd``, ``ode``, ``mass`` and ``bias`` functions.

    Parameters
    ----------
    name : str
        Library name prefix (the cache key adds the source hash).
    functions : dict
        ``{"fd": f(q, qd, u) -> qdd, "ode": f(x, u) -> xdot, "mass": f(q) -> B,
        "bias": f(q, qd) -> h}`` (CasADi SX functions with dense outputs), each with the
        parameters ``p`` as a last input if ``n_params > 0``. ``"rk4": nq`` (an int) with ``"fd"``
        adds ``rk4(x, u, h) -> (x_next, s1, s2, s3)``, one classical RK4 step of ``h`` s on the
        forward dynamics (called, not copied) and its three inner stage points.
    n_params : int
        Length of ``p`` (0: the functions have no parameter input; an empty one is added).

    Raises
    ------
    OSError
        If no library can be built (no compiler, or compilation failed).
    """

    def __init__(self, name: str, functions: dict, n_params: int = 0):
        import casadi as ca

        fns = {}
        for key, f in functions.items():
            if (key == "fd" and "ode" in functions) or key == "rk4":
                continue
            n_own = f.n_in() - (1 if n_params else 0)
            sym = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(n_own)] + [ca.SX.sym("p", n_params)]
            fns[key] = ca.Function(f"fcm_{key}", sym, [ca.densify(f(*(sym if n_params else sym[:-1])))])
        if "fd" in functions and "ode" in functions:
            # qdd is the second half of xdot: the forward dynamics calls the ode's code instead of
            # carrying a second copy of it (half the source, half the compile time)
            f = functions["fd"]
            sym = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(3)] + [ca.MX.sym("p", n_params)]
            nq = f.nnz_in(0)
            fns["fd"] = ca.Function("fcm_fd", sym, [fns["ode"](ca.vertcat(sym[0], sym[1]), sym[2], sym[3])[nq:]])
        if "rk4" in functions and "fd" in fns:
            # one classical RK4 step of the held-torque ODE (x, u, h) -> (x_next, the three inner
            # stage points), written as numpy writes it, on calls of the compiled forward dynamics
            fns["rk4"] = _rk4_step(fns["fd"], functions["rk4"], n_params)
        src = casadi_source(*fns.values()) + "\n".join(_wrapper(f, k) for k, f in fns.items())
        lib = load_library(name, src, [f"fc_{k}{x}" for k in fns for x in ("", "_batch")])
        if lib is None:
            raise OSError("no compiled model library")
        self.lib = lib
        self.n_params = int(n_params)
        self.sizes = {k: ([f.nnz_in(i) for i in range(f.n_in() - 1)], f.nnz_out(0)) for k, f in fns.items()}
        for key, f in fns.items():
            for suffix, extra in (("", []), ("_batch", [ctypes.c_int])):
                fn = getattr(lib, f"fc_{key}{suffix}")
                fn.restype = ctypes.c_int
                fn.argtypes = extra + [_P] * (f.n_in() + 1)
        self.address = {k: ctypes.cast(getattr(lib, f"fc_{k}"), ctypes.c_void_p).value for k in fns}
        self._fd = lib["fc_fd"]  # a separate function object without argtypes: arguments are
        self._fd.restype = ctypes.c_int  # prebuilt c_void_p objects (no per-call conversion)
        self._nq = self.sizes["fd"][1]
        self._local = threading.local()

    def _buffers(self):
        """Per-thread argument buffers and their addresses (ctypes releases the GIL while C runs)."""
        nq = self._nq
        buf = np.zeros(2 * nq + 2 + nq)
        base = buf.ctypes.data
        views = (buf[:nq], buf[nq:2 * nq], buf[2 * nq:2 * nq + 2], buf[2 * nq + 2:])
        ptrs = tuple(ctypes.c_void_p(a) for a in (base, base + 8 * nq, base + 16 * nq, base + 8 * (2 * nq + 2)))
        self._local.b = (views, ptrs, buf)
        return self._local.b

    def fd_single(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray, p=None) -> np.ndarray:
        """qdd for one state; non-finite if B(q) is not positive definite.

        The arguments are copied into preallocated buffers whose addresses are known, which
        avoids numpy's per-call pointer conversion (about 1 us per array). ``p``: the address of
        the parameters (a ``ctypes.c_void_p`` of C-contiguous float64 kept alive by the caller),
        for a parametric library.
        """
        try:
            (bq, bqd, bu, out), ptrs, _ = self._local.b
        except AttributeError:
            (bq, bqd, bu, out), ptrs, _ = self._buffers()
        bq[:] = q
        bqd[:] = qd
        bu[:] = u
        self._fd(ptrs[0], ptrs[1], ptrs[2], p, ptrs[3])
        return out.copy()

    def batch(self, key: str, *arrays: np.ndarray, p: np.ndarray | None = None) -> np.ndarray:
        """Evaluate function ``key`` on row-major batches (leading axis = state), with parameters ``p``."""
        sizes, n_out = self.sizes[key]
        n = arrays[0].shape[0]
        args = [np.ascontiguousarray(np.broadcast_to(a, (n, s)), dtype=float) for a, s in zip(arrays, sizes)]
        out = np.empty((n, n_out))
        pp = None if p is None else p.ctypes.data
        if getattr(self.lib, f"fc_{key}_batch")(n, *[a.ctypes.data for a in args], pp, out.ctypes.data):
            raise RuntimeError(f"compiled model function {key} failed")
        return out


def _rk4_step(fd, nq: int, n_params: int):
    """MX function ``(x, u, h[, p]) -> (x_next, s1, s2, s3)`` of one RK4 step on ``fd`` (called, not inlined)."""
    import casadi as ca

    x, u, h, p = ca.MX.sym("x", 2 * nq), ca.MX.sym("u", 2), ca.MX.sym("h"), ca.MX.sym("p", n_params)

    def accel(y):
        return ca.vertcat(y[nq:], fd(y[:nq], y[nq:], u, p))

    k1 = accel(x)
    s1 = x + 0.5 * h * k1
    k2 = accel(s1)
    s2 = x + 0.5 * h * k2
    k3 = accel(s2)
    s3 = x + h * k3
    k4 = accel(s3)
    xn = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("fcm_rk4", [x, u, h, p], [ca.vertcat(xn, s1, s2, s3)])


class BoundModel:
    """A :class:`CompiledModel` with one arm's parameter vector: the interface the arm and the
    simulator use (``fd_single``, ``batch``, ``address``, ``params``)."""

    def __init__(self, model: CompiledModel, params: np.ndarray | None = None):
        self.model = model
        p = np.zeros(0) if params is None else np.ascontiguousarray(params, dtype=float).copy()
        if p.shape != (model.n_params,):
            raise ValueError(f"parameters of length {model.n_params} expected (got {p.shape})")
        p.setflags(write=False)
        self.params = p
        self._p = p if p.size else None
        self.address = model.address
        self.params_address = p.ctypes.data if p.size else None
        self._pptr = ctypes.c_void_p(p.ctypes.data) if p.size else None

    def fd_single(self, q, qd, u):
        """See :meth:`CompiledModel.fd_single`."""
        return self.model.fd_single(q, qd, u, self._pptr)

    def batch(self, key: str, *arrays):
        """See :meth:`CompiledModel.batch`."""
        return self.model.batch(key, *arrays, p=self._p)


def compiled_model(key, functions, name: str, n_params: int = 0):
    """The :class:`CompiledModel` of ``key`` (e.g. parameters and model kind, or a parametric
    structure), built from ``functions()`` on first use; None without a compiler. Bounded by
    :data:`MAX_MODELS`."""
    from flexcontrol.model.native import compiler_available

    if compiler_available() is None:
        return None
    with _MODELS_LOCK:
        if key in _MODELS:
            _MODELS.move_to_end(key)
            return _MODELS[key]
        try:
            model = CompiledModel(name, functions(), n_params)
        except OSError:
            model = None
        _MODELS[key] = model
        while len(_MODELS) > MAX_MODELS:
            _MODELS.popitem(last=False)
        return model
