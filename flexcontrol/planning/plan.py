"""The plan object shared by every planner: feedforward torques and the state they produce.

Time in a plan runs from 0 at the start of pre-actuation; the tip starts moving at ``t_pre``.
A plan saves to NPZ (arrays ``t``, ``u_ff``, ``x_ref``, ``tip_ref`` and a JSON ``meta`` string)
and loads back with :meth:`FeedforwardPlan.load`.

Examples
--------
>>> import numpy as np
>>> t = np.arange(4) * 1e-3
>>> p = FeedforwardPlan(t=t, u_ff=np.ones((4, 2)), x_ref=np.zeros((4, 4)), tip_ref=np.zeros((4, 2)),
...                     t_pre=0.0, t_post=0.0, move_duration=3e-3, method="demo")
>>> p.rate, p.feedforward(1.5e-3).tolist()
(1000.0, [[1.0, 1.0]])
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexcontrol import checks
from flexcontrol.errors import InputError
from flexcontrol.io import atomic_path

__all__ = ["FeedforwardPlan"]

_ARRAYS = ("t", "u_ff", "x_ref", "tip_ref")

#: Deepest nesting of lists and tables in a plan file's JSON metadata (a plan's is 3 deep).
MAX_META_DEPTH = 32

#: Relative tolerance of a plan's sample period: every step of its time grid equals the first to
#: within it (the planners sample at ``k dt``; rounding leaves ~1e-12), and ``t[0] = 0`` to within
#: it times the period.
GRID_RTOL = 1e-6


@dataclass(frozen=True, eq=False)
class FeedforwardPlan:
    """A planned motion: feedforward torques and the state trajectory they produce.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Plan time grid, s (0 = start of pre-actuation).
    u_ff : ndarray, shape (n, 2)
        Feedforward torques, N m, held from ``t[k]`` to ``t[k + 1]`` (last row repeats).
    x_ref : ndarray, shape (n, 2 nq)
        Reference state (rad, m, rad/s, m/s).
    tip_ref : ndarray, shape (n, 2)
        Desired tip position, m.
    t_pre, t_post : float
        Pre- and post-actuation intervals, s.
    move_duration : float
        Duration of the tip motion, s.
    method : str
        ``"inversion"``, ``"linear-inversion"``, ``"rigid-computed-torque"`` or ``"joint-pd"``.
    success, status, message
        Outcome (``status``: ``"converged"``, ``"not-converged"``, ...).
    iterations : int
        Solver iterations (0 for closed-form plans).
    residual : float
        Largest tip error of the plan on the model it was computed for, m.
    solve_time : float
        Wall time of planning, s.
    info : dict
        Further figures (zeros, boundary mismatch, settings).
    """

    t: np.ndarray
    u_ff: np.ndarray
    x_ref: np.ndarray
    tip_ref: np.ndarray
    t_pre: float
    t_post: float
    move_duration: float
    method: str
    success: bool = True
    status: str = "converged"
    message: str = ""
    iterations: int = 0
    residual: float = 0.0
    solve_time: float = 0.0
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in _ARRAYS:
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def duration(self) -> float:
        """Total plan duration (pre + move + post), s."""
        return float(self.t[-1] - self.t[0])

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def q0(self) -> np.ndarray:
        """Initial coordinates of the plan."""
        return self.x_ref[0, : self.x_ref.shape[1] // 2].copy()

    def reference(self, t) -> np.ndarray:
        """Reference state at time(s) ``t`` (linear interpolation; held outside the plan)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.stack([np.interp(t, self.t, self.x_ref[:, i]) for i in range(self.x_ref.shape[1])], axis=-1)
        return out

    @property
    def holding_torque(self) -> np.ndarray:
        """Torque after the plan, N m: the holding torques at the end under gravity
        (``info["holding_torque_end"]``), else zero."""
        return np.asarray(self.info.get("holding_torque_end", (0.0, 0.0)), dtype=float)

    def feedforward(self, t) -> np.ndarray:
        """Held feedforward torque at time(s) ``t``, N m (after the plan :attr:`holding_torque`)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.clip(np.searchsorted(self.t, t + 1e-12, side="right") - 1, 0, len(self.t) - 1)
        u = self.u_ff[k].copy()
        u[t > self.t[-1] + 1e-12] = self.holding_torque if self.method != "joint-pd" else 0.0
        return u

    @property
    def rate(self) -> float:
        """Sample rate of the plan (the rate of a controller applying it), Hz."""
        return 1.0 / self.dt

    @property
    def peak_torque(self) -> np.ndarray:
        """Largest ``|u_ff|`` of each joint, N m."""
        return np.max(np.abs(self.u_ff), axis=0)

    @property
    def work(self) -> float:
        """Actuator work of the feedforward along the reference, ``int |u_ff . theta_dot_ref| dt``, J
        (the same integral as the ``energy_j`` of :func:`flexcontrol.design.manoeuvre_metrics`)."""
        nq = self.x_ref.shape[1] // 2
        return float(np.sum(np.abs(np.sum(self.u_ff[:-1] * self.x_ref[:-1, nq:nq + 2], axis=1))) * self.dt)

    def high_frequency_fraction(self, cutoff: float = 10.0) -> float:
        """RMS of the torque's content above ``cutoff`` Hz over the torque's RMS (the larger of the
        two joints), from the discrete Fourier transform of the held torque over the plan."""
        u = np.asarray(self.u_ff)
        F = np.fft.rfft(u, axis=0)
        f = np.fft.rfftfreq(len(u), self.dt)
        w = np.where((f == 0) | (f == f[-1]), 1.0, 2.0)[:, None]  # one-sided power
        total = np.sum(w * np.abs(F) ** 2, axis=0)
        high = np.sum((w * np.abs(F) ** 2)[f > cutoff], axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.sqrt(np.where(total > 0, high / total, 0.0))
        return float(np.max(ratio))

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write to NPZ (data only, atomic)."""
        import json

        p = Path(path)
        if p.suffix != ".npz":
            raise InputError("path", str(p), "must end in .npz")
        meta = json.dumps({k: getattr(self, k) for k in ("t_pre", "t_post", "move_duration", "method", "success",
                                                          "status", "message", "iterations", "residual",
                                                          "solve_time")} | {"info": self.info},
                          sort_keys=True, default=float)
        with atomic_path(p) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, t=self.t, u_ff=self.u_ff, x_ref=self.x_ref, tip_ref=self.tip_ref, meta=np.array(meta))
        return p

    @classmethod
    def load(cls, path: str | Path) -> "FeedforwardPlan":
        """Read a plan written by :meth:`save`; a damaged file is a one-line :class:`InputError`
        naming the file and the defect (format, arrays, shapes, finiteness, a uniform time grid from
        0, metadata)."""
        import zipfile

        p = Path(path)

        def bad(defect, got):
            got = " ".join(str(got).split())
            return InputError(f"plan file {str(p)!r}", got[:60], defect)

        try:
            checks.regular_file(f"plan file {str(p)!r}", p)  # a named pipe would block the read
            with open(p, "rb") as fh:
                head = fh.read(4)
        except OSError as err:
            raise bad("cannot be read", err.strerror or err) from None
        if not head:
            raise bad("is empty", "0 bytes")
        if head not in (b"PK\x03\x04", b"PK\x05\x06"):
            raise bad("is not an .npz archive (a zip file)", f"first bytes {head!r}")
        try:
            _check_plan_shapes(checks.npz_shapes(p), bad)   # before any array is decompressed
            with np.load(p, allow_pickle=False) as z:
                missing = [k for k in (*_ARRAYS, "meta") if k not in z.files]
                if missing:
                    raise bad("lacks the arrays of a plan", f"missing {', '.join(missing)}")
                arrays = {k: z[k] for k in _ARRAYS}
                meta = _read_meta(z["meta"], bad)
        except InputError:
            raise
        except (zipfile.BadZipFile, EOFError) as err:
            raise bad("is not a complete .npz archive (truncated)", f"{type(err).__name__}: {err}") from None
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise bad("cannot be read as a plan", f"{type(err).__name__}: {err}") from None
        _check_plan_arrays(arrays, bad)
        _check_grid(arrays["t"], meta, bad)
        _check_outcome(meta, bad, p)
        try:
            return cls(**arrays, **meta)
        except TypeError as err:
            raise bad("has unknown plan metadata", err) from None


def _check_plan_shapes(shapes: dict, bad) -> None:
    """Numbers and shapes (t (n,), u_ff (n, 2), x_ref (n, nx), tip_ref (n, 2)) from ``{name: (shape,
    dtype)}``; missing members are left to the caller."""
    if any(k not in shapes for k in _ARRAYS):
        return
    for k in _ARRAYS:
        if np.dtype(shapes[k][1]).kind not in "fiu":
            raise bad(f"array {k} must hold numbers", f"dtype {shapes[k][1]}")
    ts = shapes["t"][0]
    n = ts[0] if len(ts) == 1 else -1
    if n < 2:
        raise bad("array t must have shape (n,) with n >= 2", f"shape {ts}")
    xs = shapes["x_ref"][0]
    nx = xs[1] if len(xs) == 2 else -1
    for k, shape in (("u_ff", (n, 2)), ("x_ref", (n, nx)), ("tip_ref", (n, 2))):
        if tuple(shapes[k][0]) != shape or nx < 4 or nx > 256:
            raise bad(f"array {k} must have shape {shape}", f"shape {tuple(shapes[k][0])}")
    from flexcontrol.limits import memory_budget

    total = sum(int(np.prod(sh)) * np.dtype(dt).itemsize for sh, dt in shapes.values())
    if total > memory_budget():
        raise bad(f"would unpack to {total / 2**30:.3g} GiB, above the memory limit", f"{n} samples")


def _check_plan_arrays(a: dict, bad) -> None:
    """Numbers, shapes (:func:`_check_plan_shapes`), finiteness and increasing time."""
    _check_plan_shapes({k: (a[k].shape, a[k].dtype) for k in _ARRAYS}, bad)
    t = a["t"]
    for k in _ARRAYS:
        nonfinite = ~np.isfinite(a[k].astype(float))
        if nonfinite.any():
            raise bad(f"array {k} must be finite", f"{int(nonfinite.sum())} non-finite values")
    if not np.all(np.diff(t) > 0):
        i = int(np.argmax(~(np.diff(t) > 0)))
        raise bad("time must increase", f"t[{i + 1}] = {t[i + 1]:.6g} s after t[{i}] = {t[i]:.6g} s")


def _read_meta(value: np.ndarray, bad) -> dict:
    """The JSON table of a plan file's ``meta`` array; nesting deeper than :data:`MAX_META_DEPTH`
    is refused before it is parsed (the parser recurses once per level)."""
    import json
    import re

    if value.dtype.kind != "U" or value.shape != ():
        raise bad("must hold its metadata as one JSON text (array meta)", f"dtype {value.dtype}, shape {value.shape}")
    text = str(value)
    bare = re.sub(r'"(?:[^"\\]|\\.)*"', '""', text)  # brackets inside strings do not nest
    steps = np.frombuffer(bare.encode("utf-8"), dtype=np.uint8)
    depth = np.cumsum(np.isin(steps, (ord("["), ord("{"))).astype(np.int64)
                      - np.isin(steps, (ord("]"), ord("}"))))
    deepest = int(depth.max()) if depth.size else 0
    if deepest > MAX_META_DEPTH:
        raise bad(f"has metadata nested deeper than {MAX_META_DEPTH} levels", f"{deepest} levels")
    try:
        meta = json.loads(text)
    except (ValueError, RecursionError) as err:
        raise bad("has metadata that is not JSON", f"{type(err).__name__}: {err}") from None
    if not isinstance(meta, dict):
        raise bad("must hold its metadata as a JSON table", type(meta).__name__)
    return meta


def _check_outcome(meta: dict, bad, path) -> None:
    """A plan's outcome: ``success`` a bool, ``status`` and ``message`` texts; a plan that did not
    converge loads with a warning (it is replayed as it is, a plan is not re-solved on loading)."""
    import warnings

    from flexcontrol.errors import FlexcontrolWarning

    for key, kind in (("success", bool), ("status", str), ("message", str)):
        if key in meta and not isinstance(meta[key], kind):
            raise bad(f"metadata {key} must be a {kind.__name__}", repr(meta[key]))
    if meta.get("success") is False or meta.get("status", "converged") != "converged":
        warnings.warn(f"plan file {str(path)!r} is marked {meta.get('status', 'not converged')!r} "
                      f"({str(meta.get('message', ''))[:80]}): it is replayed as it is", FlexcontrolWarning,
                      stacklevel=4)


def _check_grid(t: np.ndarray, meta: dict, bad) -> None:
    """A plan's phases (``t_pre``, ``move_duration``, ``t_post``: times >= 0) and its time grid:
    uniform (every step the first to :data:`GRID_RTOL`), from 0 (the start of pre-actuation), and
    covering ``t_pre + move_duration + t_post`` to within one step."""
    for key in ("t_pre", "t_post", "move_duration"):
        v = meta.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise bad(f"metadata {key} must be a time >= 0 in s", repr(v))
    t = t.astype(float)
    dt = t[1] - t[0]
    steps = np.diff(t)
    off = np.abs(steps - dt) > GRID_RTOL * dt
    if off.any():
        i = int(np.argmax(off))
        raise bad(f"time grid must be uniform (step {dt:.6g} s)", f"t[{i + 1}] - t[{i}] = {steps[i]:.6g} s")
    if abs(t[0]) > GRID_RTOL * dt:
        raise bad("time grid must start at 0 s, the start of its pre-actuation", f"t[0] = {t[0]:.6g} s")
    total = meta["t_pre"] + meta["move_duration"] + meta["t_post"]
    if not total - dt * (1 + GRID_RTOL) <= t[-1] <= total + dt * (1 + GRID_RTOL):
        raise bad(f"time grid must end at t_pre + move_duration + t_post = {total:.6g} s (to within one step)",
                  f"t[-1] = {t[-1]:.6g} s")
