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
        """Read a file written by :meth:`save`, checked: format, keys, shapes, finite values and
        increasing time; a defect is an InputError naming the file and the defect (one line)."""
        p = Path(path)
        if p.suffix not in (".npz", ".csv"):
            raise _bad(p, "must end in .npz or .csv", f"suffix {p.suffix!r}")
        if not p.is_file():
            raise _bad(p, "must be an existing file", "no such file" if not p.exists() else "a folder")
        if p.stat().st_size == 0:
            raise _bad(p, "is empty", "0 bytes")
        arrays, meta = _read_npz(p) if p.suffix == ".npz" else _read_csv(p)
        _check_arrays(p, arrays)
        if not isinstance(meta, dict):
            raise _bad(p, "must hold its metadata as a JSON object", type(meta).__name__)
        names = tuple(str(n) for n in meta.get("names", ()) or ()) or tuple(f"q{i}" for i in range(arrays["q"].shape[1]))
        if len(names) != arrays["q"].shape[1]:
            raise _bad(p, f"must name the {arrays['q'].shape[1]} coordinates of q", f"{len(names)} names")
        info = meta.get("info", {})
        return cls(**arrays, success=bool(meta.get("success", True)), status=str(meta.get("status", "success")),
                   message=str(meta.get("message", "")), info=info if isinstance(info, dict) else {}, names=names)

    def to_dict(self) -> dict[str, Any]:
        """Arrays as lists, for JSON."""
        return {k: getattr(self, k).tolist() for k in _ARRAYS} | {
            "success": self.success, "status": self.status, "message": self.message}


class _Evidence(str):
    """A value shown as is in ``(got ...)`` (no quotes)."""

    def __repr__(self) -> str:
        return str(self)


def _bad(p: Path, defect: str, got) -> InputError:
    """``trajectory file 'PATH' DEFECT (got EVIDENCE)``, one line."""
    got = " ".join(str(got).split())
    return InputError(f"trajectory file {str(p)!r}", _Evidence(got[:57] + "..." if len(got) > 60 else got),
                      " ".join(defect.split()))


def _read_npz(p: Path) -> tuple[dict, dict]:
    import zipfile

    with open(p, "rb") as fh:
        head = fh.read(4)
    if head not in (b"PK\x03\x04", b"PK\x05\x06"):  # a zip file (the second: an empty one)
        raise _bad(p, "is not an .npz archive (a zip file)", f"first bytes {head!r}")
    try:
        _check_shapes(p, _npz_shapes(p))          # before any array is decompressed
        with np.load(p, allow_pickle=False) as z:
            missing = [k for k in _ARRAYS if k not in z.files]
            if missing:
                raise _bad(p, "lacks arrays of a trajectory", f"missing {', '.join(missing)}")
            arrays = {k: z[k] for k in _ARRAYS}
            meta = _meta(p, z["meta"]) if "meta" in z.files else {}
    except InputError:
        raise
    except (zipfile.BadZipFile, EOFError) as err:
        raise _bad(p, "is not a complete .npz archive (truncated or not a zip file)", f"{type(err).__name__}: {err}") from None
    except (OSError, ValueError, KeyError, TypeError, zipfile.LargeZipFile) as err:
        # ValueError covers numpy's pickled or malformed arrays and json's JSONDecodeError
        raise _bad(p, "cannot be read as a trajectory", f"{type(err).__name__}: {err}") from None
    return arrays, meta


def _meta(p: Path, value: np.ndarray) -> dict:
    """The JSON table of a trajectory file's ``meta`` array (a text, bounded in depth)."""
    from flexcontrol.checks import json_text

    if value.dtype.kind != "U" or value.shape != ():
        raise _bad(p, "must hold its metadata as one JSON text (array meta)", f"dtype {value.dtype}, shape {value.shape}")
    return json_text(f"trajectory file {str(p)!r} metadata", str(value))


def _csv_meta(p: Path, text: str) -> dict:
    from flexcontrol.checks import json_text

    return json_text(f"trajectory file {str(p)!r} metadata", text)


def _npz_shapes(p: Path) -> dict:
    from flexcontrol.checks import npz_shapes

    return npz_shapes(p)


def _check_shapes(p: Path, shapes: dict) -> None:
    """Numbers and shapes (t (n,), q and qd (n, nq), u and tip (n, 2), energy (n,)) from ``{name:
    (shape, dtype)}``, and the memory budget of all of them; missing members are left to the caller."""
    from flexcontrol.limits import memory_budget

    if any(k not in shapes for k in _ARRAYS):
        return
    for k in _ARRAYS:
        if np.dtype(shapes[k][1]).kind not in "fiu":
            raise _bad(p, f"array {k} must hold numbers", f"dtype {shapes[k][1]}")
    ts, qs = tuple(shapes["t"][0]), tuple(shapes["q"][0])
    n = ts[0] if len(ts) == 1 else -1
    if n < 1:
        raise _bad(p, "array t must have shape (n,) with n >= 1", f"shape {ts}")
    nq = qs[1] if len(qs) == 2 else -1
    want = dict(q=(n, nq), qd=(n, nq), u=(n, 2), tip=(n, 2), energy=(n,))
    for k, shape in want.items():
        if tuple(shapes[k][0]) != shape or nq < 2:
            raise _bad(p, f"array {k} must have shape {shape} ({n} samples, nq >= 2)", f"shape {tuple(shapes[k][0])}")
    total = sum(int(np.prod(sh)) * np.dtype(dt).itemsize for sh, dt in shapes.values())
    if total > memory_budget():
        raise _bad(p, f"would unpack to {total / 2**30:.3g} GiB, above the memory limit", f"{n} samples")


def _read_csv(p: Path) -> tuple[dict, dict]:
    try:
        text = p.read_text()
        first, rest = text.split("\n", 1)
        meta = _csv_meta(p, first[2:]) if first.startswith("# ") else {}
        header, body = rest.split("\n", 1) if first.startswith("# ") else (first, rest)
        data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2)
    except InputError:
        raise
    except (OSError, ValueError, UnicodeDecodeError) as err:
        raise _bad(p, "cannot be read as a trajectory CSV", f"{type(err).__name__}: {err}") from None
    ncol = data.shape[1]
    if ncol < 10 or (ncol - 6) % 2 or len(header.split(",")) != ncol:
        raise _bad(p, "must have columns t, nq coordinates, nq rates, u1, u2, tip_x, tip_y, energy",
                   f"{ncol} data columns, {len(header.split(','))} header names")
    nq = (ncol - 6) // 2
    return dict(t=data[:, 0], q=data[:, 1:1 + nq], qd=data[:, 1 + nq:1 + 2 * nq], u=data[:, 1 + 2 * nq:3 + 2 * nq],
                tip=data[:, 3 + 2 * nq:5 + 2 * nq], energy=data[:, -1]), meta


def _check_arrays(p: Path, a: dict) -> None:
    """Shapes (:func:`_check_shapes`), numeric finite values, at least one sample and strictly
    increasing time."""
    _check_shapes(p, {k: (a[k].shape, a[k].dtype) for k in _ARRAYS})
    t = a["t"]
    n = t.shape[0]
    for k in _ARRAYS:
        bad = ~np.isfinite(a[k].astype(float))
        if bad.any():
            i = int(np.argwhere(bad)[0][0])
            raise _bad(p, f"array {k} must be finite", f"{int(bad.sum())} non-finite values, first at sample {i}")
    if n > 1 and not np.all(np.diff(t) > 0):
        i = int(np.argmax(~(np.diff(t) > 0)))
        raise _bad(p, "time must increase", f"t[{i + 1}] = {t[i + 1]:.6g} s after t[{i}] = {t[i]:.6g} s")
