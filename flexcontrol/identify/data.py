"""Measured records for identification: joint angles, joint torques and (optionally) root
curvatures on a uniform time grid.

A record file is CSV with a header line ``t,theta1,theta2,u1,u2`` (s, rad, rad, N m, N m) and one
row per sample; ``u[k]`` acts from ``t[k]`` to ``t[k + 1]`` (a zero-order hold, as the simulator
applies it). The samples must be uniform in time: the fit simulates the candidate arm on the
record's own grid.

Root bending, optional: two more columns after the five, either

* ``kappa1,kappa2``: the root curvature ``w_i''(0)`` of each link, 1/m (positive when the link
  bends towards positive rotation, the sign of the model's ``sum_j phi_ij''(0) delta_ij``); or
* ``strain1,strain2``: the strain a gauge at each link's root reads (dimensionless; write
  microstrain as ``1e-6``), with the gauge offset ``c_i`` (m, the gauge's signed distance from the
  neutral axis) given to :func:`read_record` (``gauge_offset=``, the CLI's ``--gauge-offset``):
  ``kappa_i = strain_i / c_i``. A strain column without an offset is refused: the file does not
  say where its gauge sits.

Examples
--------
>>> import numpy as np
>>> t = np.arange(10) * 1e-3
>>> rec = JointRecord(t, np.zeros((10, 2)), np.ones((10, 2)))
>>> rec.step, rec.duration
(0.001, 0.009)
>>> held(rec.t, rec.u)(np.array([0.0, 0.0025])).tolist()
[[1.0, 1.0], [1.0, 1.0]]
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexcontrol.errors import InputError

__all__ = ["JointRecord", "COLUMNS", "CURVATURE_COLUMNS", "STRAIN_COLUMNS", "held", "read_record"]

#: Column names of a record file, in order.
COLUMNS = ("t", "theta1", "theta2", "u1", "u2")
#: Optional root-bending columns after :data:`COLUMNS`: curvatures (1/m) or gauge strains.
CURVATURE_COLUMNS = ("kappa1", "kappa2")
STRAIN_COLUMNS = ("strain1", "strain2")
#: Largest relative deviation of a sample interval from the mean interval.
UNIFORM_RTOL = 1e-6
#: Largest record file read, bytes (a 20 s record at 1 kHz is about 2 MB).
MAX_FILE_BYTES = 500_000_000
#: Fewest samples a record may have.
MIN_SAMPLES = 10


@dataclass(frozen=True)
class JointRecord:
    """Joint angles and torques sampled on a uniform grid.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s (uniform, starting anywhere; the fit starts the arm at rest at ``t[0]``).
    theta : array_like, shape (n, 2)
        Joint angles theta1, theta2, rad.
    u : array_like, shape (n, 2)
        Joint torques u1, u2, N m, each held until the next sample.
    source : str
        Where the record came from (named in errors).
    kappa : array_like, shape (n, 2), optional
        Measured root curvatures of link 1 and link 2, 1/m (None: not measured).
    """

    t: np.ndarray
    theta: np.ndarray
    u: np.ndarray
    source: str = "record"
    kappa: np.ndarray | None = None

    def __post_init__(self):
        t = np.array(self.t, dtype=float)
        th = np.array(self.theta, dtype=float)
        u = np.array(self.u, dtype=float)
        arrays = [("t", t), ("theta", th), ("u", u)]
        if self.kappa is not None:
            arrays.append(("kappa", np.array(self.kappa, dtype=float)))
        n = t.shape[0] if t.ndim == 1 else -1
        if n < MIN_SAMPLES:
            raise InputError(f"{self.source} t", t.shape, f"must be at least {MIN_SAMPLES} samples in one column")
        for name, arr in arrays[1:]:
            if arr.shape != (n, 2):
                raise InputError(f"{self.source} {name}", arr.shape, f"must have shape ({n}, 2)")
        for name, arr in arrays:
            if not np.all(np.isfinite(arr)):
                row = int(np.argmax(~np.all(np.isfinite(arr.reshape(n, -1)), axis=1)))
                raise InputError(f"{self.source} {name}", f"row {row + 1}", "must hold finite numbers only")
        dt = np.diff(t)
        if np.any(dt <= 0):
            row = int(np.argmax(dt <= 0)) + 1
            raise InputError(f"{self.source} t", f"{float(t[row])!r} s at row {row + 1}", "must increase")
        mean = float((t[-1] - t[0]) / (n - 1))
        worst = float(np.max(np.abs(dt - mean)))
        if worst > UNIFORM_RTOL * mean:
            raise InputError(f"{self.source} t", f"intervals {dt.min():.6g} to {dt.max():.6g} s",
                             "must be uniformly sampled")
        for name, arr in arrays:
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def step(self) -> float:
        """Sample interval, s."""
        return float(round((self.t[-1] - self.t[0]) / (len(self.t) - 1), 12))

    @property
    def duration(self) -> float:
        """Time span of the record, s."""
        return float(round(self.t[-1] - self.t[0], 12))

    def to_csv(self, path: str | Path) -> None:
        """Write the record as a CSV file (atomically; see the module docstring)."""
        from flexcontrol.io import atomic_path

        cols, names = [self.t, self.theta, self.u], COLUMNS
        if self.kappa is not None:
            cols, names = cols + [self.kappa], COLUMNS + CURVATURE_COLUMNS
        with atomic_path(path) as tmp:
            np.savetxt(tmp, np.column_stack(cols), delimiter=",", fmt="%.17g", header=",".join(names), comments="")


def held(t, u):
    """A torque function ``u(t)`` (N m) holding each row of ``u`` from ``t[k]`` to ``t[k + 1]``.

    Times before ``t[0]`` give zero torque; vectorised over an array of times.
    """
    times = np.asarray(t, dtype=float) - 1e-9 * max(1.0, float(np.max(np.abs(t))))
    vals = np.asarray(u, dtype=float)

    def torque(tt):
        tt = np.asarray(tt, dtype=float)
        idx = np.searchsorted(times, np.atleast_1d(tt), side="right") - 1
        out = np.where((idx >= 0)[:, None], vals[np.clip(idx, 0, None)], 0.0)
        return out[0] if tt.ndim == 0 else out

    return torque


def _gauge_offsets(field: str, gauge_offset) -> np.ndarray:
    """The two gauge offsets (m) as an array: finite and non-zero."""
    try:
        c = np.array(gauge_offset, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        c = np.zeros(0)
    if c.shape != (2,) or not np.all(np.isfinite(c)) or np.any(c == 0):
        raise InputError(f"{field} gauge_offset", gauge_offset,
                         "must be two finite non-zero distances from the neutral axis, m (link 1, link 2)")
    return c


def _columns(field: str, header: str) -> tuple[str, ...]:
    """The header's column names, checked against the accepted layouts."""
    cols = tuple(c.strip().lower() for c in header.lstrip("#").split(","))
    if cols[:len(COLUMNS)] != COLUMNS or cols[len(COLUMNS):] not in ((), CURVATURE_COLUMNS, STRAIN_COLUMNS):
        extra = f" [,{','.join(CURVATURE_COLUMNS)} | ,{','.join(STRAIN_COLUMNS)}]"
        raise InputError(field, header.strip()[:60], f"must start with the header line {','.join(COLUMNS)}{extra}")
    return cols


def read_record(path: str | Path, *, gauge_offset=None) -> JointRecord:
    """Read a record file (see the module docstring).

    Parameters
    ----------
    path : str or Path
        The CSV file.
    gauge_offset : (float, float), optional
        Distance of each link's root strain gauge from the neutral axis, m (signed); needed by a
        file with ``strain1,strain2`` columns, which become curvatures ``strain / c`` (1/m).

    Raises
    ------
    InputError
        If the file cannot be read, is not numeric CSV with the five (or seven) columns, its
        samples are not finite, increasing and uniform in time, or it has strain columns and no
        gauge offset.
    """
    p = Path(path)
    field = f"data {str(p)!r}"
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise InputError(field, f"{size} bytes", f"is larger than a record file may be ({MAX_FILE_BYTES} bytes)")
        lines = p.read_text(encoding="utf-8").splitlines()
    except OSError as err:
        raise InputError(field, str(p), f"cannot be read ({err.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(field, str(p), "is not UTF-8 text") from None
    cols = _columns(field, lines[0] if lines else "")
    strain = cols[len(COLUMNS):] == STRAIN_COLUMNS
    c = _gauge_offsets(field, gauge_offset) if gauge_offset is not None else None
    if strain and c is None:
        raise InputError(f"{field} strain1", "no gauge offset", "needs the gauge offset c, m (gauge_offset, "
                                                                 "--gauge-offset) to become a curvature strain / c")
    rows = [ln for ln in lines[1:] if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise InputError(field, "a header only", "must hold samples below its header")
    try:
        data = np.loadtxt(rows, delimiter=",", ndmin=2)
    except ValueError as err:
        raise InputError(field, " ".join(str(err).split())[:80], f"must hold numbers only, in "
                                                                 f"{len(cols)} columns") from None
    if data.shape[1] != len(cols):
        raise InputError(field, f"{data.shape[1]} columns", f"must have {len(cols)} columns {','.join(cols)}")
    kappa = None
    if len(cols) > len(COLUMNS):
        kappa = data[:, 5:7] / c if strain else data[:, 5:7]
    return JointRecord(data[:, 0], data[:, 1:3], data[:, 3:5], source=field, kappa=kappa)
