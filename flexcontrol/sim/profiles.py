"""Open-loop joint-torque profiles, and their text syntax.

A profile is a sum of terms; each term is one of (torques in N m, times in s)::

    zero                      no torque
    const:U1,U2               constant torques
    step:U1,U2,T0             0 before T0, (U1, U2) from T0 on
    pulse:U1,U2,T[,T0]        bang-bang: +U on [T0, T0+T), -U on [T0+T, T0+2T), then 0
    csv:PATH                  rows "t,u1,u2", each held until the next row's time (0 before)

Terms are joined with ``+``, e.g. ``pulse:0.2,0,0.5+step:0,0.01,1``.

Examples
--------
>>> p = TorqueProfile.parse("pulse:0.2,0,0.5")
>>> p([0.1, 0.6, 1.2]).tolist()
[[0.2, 0.0], [-0.2, 0.0], [0.0, 0.0]]
>>> p.breakpoints
(0.0, 0.5, 1.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexcontrol.errors import InputError

__all__ = ["TorqueProfile"]


@dataclass(frozen=True)
class _Term:
    kind: str
    values: tuple[float, ...]
    table: tuple[tuple[float, float, float], ...] = ()


def _floats(spec: str, text: str, n_min: int, n_max: int) -> tuple[float, ...]:
    parts = [s for s in text.split(",")]
    if not n_min <= len(parts) <= n_max:
        raise InputError("torque", spec, f"needs {n_min}{'' if n_min == n_max else f'-{n_max}'} comma-separated numbers")
    out = []
    for s in parts:
        try:
            v = float(s)
        except ValueError:
            raise InputError("torque", spec, f"has a non-number {s.strip()!r}") from None
        if not math.isfinite(v):
            raise InputError("torque", spec, "has a non-finite number")
        out.append(v)
    return tuple(out)


@dataclass(frozen=True)
class TorqueProfile:
    """A piecewise-constant joint-torque profile u(t), N m (see the module docstring)."""

    terms: tuple[_Term, ...]
    spec: str = ""

    @classmethod
    def parse(cls, spec: str) -> "TorqueProfile":
        """Parse the text syntax; raises :class:`InputError` naming the bad term."""
        if not isinstance(spec, str) or not spec.strip():
            raise InputError("torque", spec, "must be a profile such as 'pulse:0.2,0,0.5'")
        terms = []
        for raw in spec.split("+"):
            term = raw.strip()
            kind, _, args = term.partition(":")
            kind = kind.strip().lower()
            if kind == "zero" and not args:
                continue
            if kind == "const":
                terms.append(_Term("const", _floats(term, args, 2, 2)))
            elif kind == "step":
                terms.append(_Term("step", _floats(term, args, 3, 3)))
            elif kind == "pulse":
                v = _floats(term, args, 3, 4)
                if v[2] <= 0:
                    raise InputError("torque", term, "pulse duration T must be > 0")
                if len(v) == 4 and v[3] < 0:
                    raise InputError("torque", term, "pulse start T0 must be >= 0")
                terms.append(_Term("pulse", v if len(v) == 4 else v + (0.0,)))
            elif kind == "csv":
                terms.append(_Term("csv", (), _read_csv(term, args.strip())))
            else:
                raise InputError("torque", term, "is not a profile term (zero, const, step, pulse, csv)")
        return cls(tuple(terms), spec)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Times (s) at which the torque may jump."""
        pts = {0.0}
        for tm in self.terms:
            if tm.kind == "step":
                pts.add(tm.values[2])
            elif tm.kind == "pulse":
                T, T0 = tm.values[2], tm.values[3]
                pts.update((T0, T0 + T, T0 + 2 * T))
            elif tm.kind == "csv":
                pts.update(r[0] for r in tm.table)
        return tuple(sorted(pts))

    def __call__(self, t) -> np.ndarray:
        """Torques at times ``t`` (s): shape (2,) for a scalar, (N, 2) for an array."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        u = np.zeros((len(tt), 2))
        for tm in self.terms:
            if tm.kind == "const":
                u += np.array(tm.values)
            elif tm.kind == "step":
                u += np.where((tt >= tm.values[2])[:, None], np.array(tm.values[:2]), 0.0)
            elif tm.kind == "pulse":
                U = np.array(tm.values[:2])
                T, T0 = tm.values[2], tm.values[3]
                on = (tt >= T0) & (tt < T0 + T)
                off = (tt >= T0 + T) & (tt < T0 + 2 * T)
                u += on[:, None] * U - off[:, None] * U
            elif tm.kind == "csv":
                times = np.array([r[0] for r in tm.table])
                vals = np.array([r[1:] for r in tm.table])
                idx = np.searchsorted(times, tt, side="right") - 1
                u += np.where((idx >= 0)[:, None], vals[np.clip(idx, 0, None)], 0.0)
        return u[0] if np.ndim(t) == 0 else u


#: Largest torque CSV read, bytes (a million samples of three numbers).
MAX_CSV_BYTES = 100_000_000


def _read_csv(term: str, path: str) -> tuple[tuple[float, float, float], ...]:
    from flexcontrol.checks import regular_file

    p = regular_file("torque", path)          # no pipe, device or socket: those may never end
    try:
        size = p.stat().st_size
        if size > MAX_CSV_BYTES:
            raise InputError("torque", term, f"names a file of {size} bytes, above the {MAX_CSV_BYTES} bytes a torque "
                                             "profile may have")
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError:
        raise InputError("torque", term, "names a file that cannot be read") from None
    if not any(ln.strip() and not ln.lstrip().startswith("#") for ln in text.splitlines()):
        raise InputError("torque", term, "names a file with no data rows (expected t,u1,u2)")
    try:
        data = np.loadtxt(text.splitlines(), delimiter=",", ndmin=2, comments="#")
    except ValueError:
        raise InputError("torque", term, "names a file that is not numeric CSV 't,u1,u2'") from None
    if data.shape[1] != 3 or len(data) == 0:
        raise InputError("torque", term, "file must have three columns t,u1,u2")
    if not np.all(np.isfinite(data)):
        raise InputError("torque", term, "file has non-finite values")
    if np.any(np.diff(data[:, 0]) <= 0):
        raise InputError("torque", term, "file times must increase")
    return tuple((float(t), float(u1), float(u2)) for t, u1, u2 in data)
