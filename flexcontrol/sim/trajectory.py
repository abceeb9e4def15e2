"""The trajectory value object returned by :func:`flexcontrol.simulate`.

Files are data only: NPZ (loaded with ``allow_pickle=False``) or CSV, written atomically.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.io import atomic_path, atomic_write_text

__all__ = ["Trajectory"]

_ARRAYS = ("t", "q", "qd", "u", "tip", "energy")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A simulated (or planned) motion of the arm, with its outcome.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time, s.
    q, qd : ndarray, shape (n, nq)
        Coordinates (rad, m) and rates (rad/s, m/s).
    u : ndarray, shape (n, 2)
        Joint torques, N m; ``u[k]`` acts from ``t[k]`` to ``t[k + 1]`` (the last row repeats).
    tip : ndarray, shape (n, 2)
        Tip position, m.
    energy : ndarray, shape (n,)
        Total mechanical energy, J.
    success : bool
        True if the run reached its end time.
    status : str
        ``"success"`` or the reason it stopped: ``"diverged"`` (non-finite state),
        ``"model-invalid"`` (B(q) not positive definite or a deflection out of the declared
        range), ``"step-size"``, ``"max-steps"``, ``"model-error"``, ``"controller-error"``;
        studies add ``"unstable"``, ``"interrupted"`` and ``"joint-limit"``.
    message : str
        One-line human-readable outcome, with the time of failure.
    info : dict
        Solver statistics and settings (JSON-serialisable).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    tip: np.ndarray
    energy: np.ndarray
    success: bool = True
    status: str = "success"
    message: str = ""
    info: dict = field(default_factory=dict)
    names: tuple[str, ...] = ("theta1", "theta2", "delta11", "delta12", "delta21", "delta22")

    def __post_init__(self):
        for name in _ARRAYS:
            arr = np.asarray(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def x(self) -> np.ndarray:
        """State (q, qd), shape (n, 2 nq)."""
        return np.hstack([self.q, self.qd])

    @property
    def duration(self) -> float:
        """Simulated time span, s."""
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def __len__(self) -> int:
        return len(self.t)

    def __repr__(self) -> str:
        return (f"Trajectory(n={len(self.t)}, t=[{self.t[0]:.3g}, {self.t[-1]:.3g}] s, "
                f"status={self.status!r})")

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write to ``.npz`` or ``.csv`` (by suffix), atomically. Returns the path.

        The file holds data only and is bit-identical for identical inputs: the volatile
        ``info["wall_time_s"]`` is not written.
        """
        p = Path(path)
        info = {k: v for k, v in self.info.items() if k != "wall_time_s"}
        meta = json.dumps({"success": self.success, "status": self.status, "message": self.message,
                           "info": info, "names": list(self.names)}, sort_keys=True, default=float)
        if p.suffix == ".npz":
            with atomic_path(p) as tmp:
                with open(tmp, "wb") as fh:
                    np.savez(fh, t=self.t, q=self.q, qd=self.qd, u=self.u, tip=self.tip, energy=self.energy,
                             meta=np.array(meta))
        elif p.suffix == ".csv":
            cols = (["t"] + list(self.names) + [f"{n}_rate" for n in self.names] + ["u1", "u2", "tip_x", "tip_y", "energy"])
            data = np.column_stack([self.t, self.q, self.qd, self.u, self.tip, self.energy])
            buf = io.StringIO()
            buf.write(f"# {meta}\n")
            buf.write(",".join(cols) + "\n")
            np.savetxt(buf, data, delimiter=",", fmt="%.17g")
            atomic_write_text(p, buf.getvalue())
        else:
            raise InputError("path", str(p), "must end in .npz or .csv")
        return p

    @classmethod
    def load(cls, path: str | Path) -> "Trajectory":
        """Read a file written by :meth:`save`."""
        p = Path(path)
        if p.suffix == ".npz":
            try:
                with np.load(p, allow_pickle=False) as z:
                    arrays = {k: z[k] for k in _ARRAYS}
                    meta = json.loads(str(z["meta"])) if "meta" in z else {}
            except (OSError, ValueError, KeyError) as err:
                raise InputError("path", str(p), f"is not a trajectory file ({err})") from None
        elif p.suffix == ".csv":
            try:
                text = p.read_text()
                first, rest = text.split("\n", 1)
                meta = json.loads(first[2:]) if first.startswith("# ") else {}
                header, body = rest.split("\n", 1)
                data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2)
            except (OSError, ValueError) as err:
                raise InputError("path", str(p), f"is not a trajectory file ({err})") from None
            nq = (data.shape[1] - 6) // 2
            arrays = dict(t=data[:, 0], q=data[:, 1:1 + nq], qd=data[:, 1 + nq:1 + 2 * nq],
                          u=data[:, 1 + 2 * nq:3 + 2 * nq], tip=data[:, 3 + 2 * nq:5 + 2 * nq], energy=data[:, -1])
        else:
            raise InputError("path", str(p), "must end in .npz or .csv")
        names = tuple(meta.get("names", ())) or tuple(f"q{i}" for i in range(arrays["q"].shape[1]))
        return cls(**arrays, success=bool(meta.get("success", True)), status=meta.get("status", "success"),
                   message=meta.get("message", ""), info=meta.get("info", {}), names=names)

    def to_dict(self) -> dict[str, Any]:
        """Arrays as lists, for JSON."""
        return {k: getattr(self, k).tolist() for k in _ARRAYS} | {
            "success": self.success, "status": self.status, "message": self.message}
