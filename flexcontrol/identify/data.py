"""Measured records for identification: joint angles and joint torques on a uniform time grid.

A record file is CSV with a header line ``t,theta1,theta2,u1,u2`` (s, rad, rad, N m, N m) and one
row per sample; ``u[k]`` acts from ``t[k]`` to ``t[k + 1]`` (a zero-order hold, as the simulator
applies it). The samples must be uniform in time: the fit simulates the candidate arm on the
record's own grid.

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

__all__ = ["JointRecord", "COLUMNS", "held", "read_record"]

#: Column names of a record file, in order.
COLUMNS = ("t", "theta1", "theta2", "u1", "u2")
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
    """

    t: np.ndarray
    theta: np.ndarray
    u: np.ndarray
    source: str = "record"

    def __post_init__(self):
        t = np.array(self.t, dtype=float)
        th = np.array(self.theta, dtype=float)
        u = np.array(self.u, dtype=float)
        n = t.shape[0] if t.ndim == 1 else -1
        if n < MIN_SAMPLES:
            raise InputError(f"{self.source} t", t.shape, f"must be at least {MIN_SAMPLES} samples in one column")
        for name, arr in (("theta", th), ("u", u)):
            if arr.shape != (n, 2):
                raise InputError(f"{self.source} {name}", arr.shape, f"must have shape ({n}, 2)")
        for name, arr in (("t", t), ("theta", th), ("u", u)):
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
        for name, arr in (("t", t), ("theta", th), ("u", u)):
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

        with atomic_path(path) as tmp:
            np.savetxt(tmp, np.column_stack([self.t, self.theta, self.u]), delimiter=",", fmt="%.17g",
                       header=",".join(COLUMNS), comments="")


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


def read_record(path: str | Path) -> JointRecord:
    """Read a record file (see the module docstring).

    Raises
    ------
    InputError
        If the file cannot be read, is not numeric CSV with the five columns, or its samples are
        not finite, increasing and uniform in time.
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
    header = lines[0] if lines else ""
    cols = tuple(c.strip().lower() for c in header.lstrip("#").split(","))
    if cols != COLUMNS:
        raise InputError(field, header.strip()[:60], f"must start with the header line {','.join(COLUMNS)}")
    rows = [ln for ln in lines[1:] if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise InputError(field, "a header only", "must hold samples below its header")
    try:
        data = np.loadtxt(rows, delimiter=",", ndmin=2)
    except ValueError as err:
        raise InputError(field, " ".join(str(err).split())[:80], f"must hold numbers only, in "
                                                                 f"{len(COLUMNS)} columns") from None
    if data.shape[1] != len(COLUMNS):
        raise InputError(field, f"{data.shape[1]} columns", f"must have {len(COLUMNS)} columns "
                                                            f"{','.join(COLUMNS)}")
    return JointRecord(data[:, 0], data[:, 1:3], data[:, 3:5], source=field)
