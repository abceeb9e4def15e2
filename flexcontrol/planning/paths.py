"""Tip trajectories in the plane and the rigid arm's inverse kinematics.

A :class:`TipPath` gives the desired tip position and its first two time derivatives
(m, m/s, m/s^2) over ``0 <= t <= duration``; before 0 and after ``duration`` the tip rests at the
end points. Rest-to-rest timing laws are polynomials of degree 5, 7 or 9 with vanishing
derivatives (up to order 2, 3 or 4) at both ends.

Examples
--------
>>> import numpy as np
>>> p = line((0.6, -0.2), (0.6, 0.2), 1.5)
>>> np.round(p.position([0.0, 0.75, 1.5]), 6).tolist()
[[0.6, -0.2], [0.6, 0.0], [0.6, 0.2]]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flexcontrol.errors import InputError

__all__ = ["TipPath", "line", "arc", "sampled", "timing_law", "inverse_kinematics", "rigid_joint_path", "LAWS"]

#: Timing laws s(tau), tau in [0, 1]: coefficients of tau^k.
LAWS = {
    "quintic": {3: 10.0, 4: -15.0, 5: 6.0},
    "septic": {4: 35.0, 5: -84.0, 6: 70.0, 7: -20.0},
    "nonic": {5: 126.0, 6: -420.0, 7: 540.0, 8: -315.0, 9: 70.0},
}


def timing_law(name: str, tau):
    """s, s', s'' of a rest-to-rest timing law at ``tau`` (clipped to [0, 1])."""
    if name not in LAWS:
        raise InputError("law", name, f"is not a timing law (known: {', '.join(LAWS)})")
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    s = np.zeros_like(tau)
    ds = np.zeros_like(tau)
    dds = np.zeros_like(tau)
    for k, c in LAWS[name].items():
        s += c * tau**k
        ds += c * k * tau ** (k - 1)
        dds += c * k * (k - 1) * tau ** (k - 2)
    return s, ds, dds


def _finite_pair(name, v):
    try:
        a = np.asarray(v, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(name, v, "must be two numbers (x, y) in m") from None
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise InputError(name, v, "must be two finite numbers (x, y) in m")
    return a


def _duration(v):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise InputError("duration", v, "must be a finite time > 0 in s")
    return float(v)


@dataclass(frozen=True, eq=False)
class TipPath:
    """A rest-to-rest tip trajectory.

    Use :func:`line`, :func:`arc` or :func:`sampled` to build one.
    """

    kind: str
    duration: float
    law: str
    data: dict = field(default_factory=dict)

    def _geometry(self, s):
        d = self.data
        if self.kind == "line":
            a, b = d["start"], d["end"]
            p = a + s[:, None] * (b - a)
            dp = np.broadcast_to(b - a, p.shape)
            return p, dp, np.zeros_like(p)
        if self.kind == "arc":
            c, r, f0, f1 = d["center"], d["radius"], d["angle0"], d["angle1"]
            f = f0 + s * (f1 - f0)
            df = f1 - f0
            e = np.stack([np.cos(f), np.sin(f)], axis=1)
            n = np.stack([-np.sin(f), np.cos(f)], axis=1)
            return c + r * e, r * df * n, -r * df**2 * e
        raise AssertionError(self.kind)

    def evaluate(self, t):
        """Position, velocity, acceleration at times ``t`` (s): three arrays (N, 2)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.kind == "sampled":
            spl = self.data["spline"]
            tc = np.clip(t, 0.0, self.duration)
            inside = ((t >= 0.0) & (t <= self.duration))[:, None]
            return spl(tc), spl(tc, 1) * inside, spl(tc, 2) * inside
        T = self.duration
        s, ds, dds = timing_law(self.law, t / T)
        p, dp, ddp = self._geometry(s)
        v = dp * (ds / T)[:, None]
        a = ddp * (ds / T)[:, None] ** 2 + dp * (dds / T**2)[:, None]
        return p, v, a

    def position(self, t):
        """Tip position (m) at times ``t``: array (N, 2)."""
        return self.evaluate(t)[0]

    def retimed(self, duration: float) -> "TipPath":
        """The same geometry and timing law traversed in ``duration`` s."""
        T = _duration(duration)
        if self.kind != "sampled":
            return TipPath(self.kind, T, self.law, dict(self.data))
        from scipy.interpolate import BSpline

        spl = self.data["spline"]
        return TipPath("sampled", T, self.law, {"spline": BSpline(spl.t * (T / self.duration), spl.c, spl.k)})

    @property
    def start(self) -> np.ndarray:
        return self.position([0.0])[0]

    @property
    def end(self) -> np.ndarray:
        return self.position([self.duration])[0]

    @property
    def length(self) -> float:
        """Path length, m (by dense sampling)."""
        p = self.position(np.linspace(0, self.duration, 2001))
        return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def line(start, end, duration: float, *, law: str = "septic") -> TipPath:
    """Straight rest-to-rest line from ``start`` to ``end`` (m) in ``duration`` s."""
    a, b = _finite_pair("start", start), _finite_pair("end", end)
    if np.allclose(a, b):
        raise InputError("end", end, "must differ from start")
    timing_law(law, 0.0)
    return TipPath("line", _duration(duration), law, {"start": a, "end": b})


def arc(center, radius: float, angle0: float, angle1: float, duration: float, *, law: str = "septic") -> TipPath:
    """Circular arc (centre in m, radius in m, angles in rad) traversed rest-to-rest."""
    c = _finite_pair("center", center)
    if not (isinstance(radius, (int, float)) and math.isfinite(radius) and radius > 0):
        raise InputError("radius", radius, "must be > 0 in m")
    for nm, v in (("angle0", angle0), ("angle1", angle1)):
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise InputError(nm, v, "must be a finite angle in rad")
    if angle0 == angle1:
        raise InputError("angle1", angle1, "must differ from angle0")
    timing_law(law, 0.0)
    return TipPath("arc", _duration(duration), law, {"center": c, "radius": float(radius),
                                                      "angle0": float(angle0), "angle1": float(angle1)})


def sampled(t, xy) -> TipPath:
    """A user-given sampled path with its timing: times ``t`` (s, increasing from 0) and
    positions ``xy`` (N, 2) in m, interpolated by a quintic spline (C^4)."""
    from scipy.interpolate import make_interp_spline

    t = np.asarray(t, dtype=float)
    xy = np.asarray(xy, dtype=float)
    if t.ndim != 1 or len(t) < 6 or not np.all(np.isfinite(t)) or t[0] != 0.0 or np.any(np.diff(t) <= 0):
        raise InputError("t", "samples", "must be >= 6 increasing finite times starting at 0 s")
    if xy.shape != (len(t), 2) or not np.all(np.isfinite(xy)):
        raise InputError("xy", xy.shape, f"must be ({len(t)}, 2) finite positions in m")
    spl = make_interp_spline(t, xy, k=5)
    return TipPath("sampled", float(t[-1]), "spline", {"spline": spl})


# ---------------------------------------------------------------------- rigid kinematics
def inverse_kinematics(lengths, p, *, elbow: str = "positive", where: str = "tip") -> np.ndarray:
    """Joint angles (rad) of the rigid arm that put the tip at ``p`` (m).

    Parameters
    ----------
    lengths : (float, float)
        Link lengths, m.
    p : array_like, shape (2,) or (N, 2)
        Tip positions, m.
    elbow : {"positive", "negative"}
        Sign of theta2.

    Raises
    ------
    InputError
        If a point is outside the workspace (names the first such point).
    """
    if elbow not in ("positive", "negative"):
        raise InputError("elbow", elbow, "must be 'positive' or 'negative' (sign of theta2)")
    l1, l2 = lengths
    p = np.asarray(p, dtype=float)
    pp = np.atleast_2d(p)
    r2 = np.sum(pp**2, axis=1)
    c2 = (r2 - l1**2 - l2**2) / (2 * l1 * l2)
    bad = np.flatnonzero((c2 > 1.0) | (c2 < -1.0))
    if len(bad):
        i = int(bad[0])
        raise InputError(where, pp[i].tolist(), f"is outside the workspace (reach {abs(l1 - l2):g} to {l1 + l2:g} m from the base)")
    th2 = np.arccos(np.clip(c2, -1.0, 1.0)) * (1.0 if elbow == "positive" else -1.0)
    th1 = np.arctan2(pp[:, 1], pp[:, 0]) - np.arctan2(l2 * np.sin(th2), l1 + l2 * np.cos(th2))
    out = np.stack([th1, th2], axis=1)
    return out[0] if p.ndim == 1 else out


def rigid_joint_path(lengths, path: TipPath, t, *, elbow: str = "positive", singular_margin: float = 0.05):
    """Joint positions, rates and accelerations of the rigid arm along ``path`` at times ``t``.

    Raises :class:`InputError` naming the time if the path leaves the workspace or comes within
    ``singular_margin`` (|sin theta2|) of the stretched or folded singularity.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    p, v, a = path.evaluate(t)
    l1, l2 = lengths
    r2 = np.sum(p**2, axis=1)
    c2 = (r2 - l1**2 - l2**2) / (2 * l1 * l2)
    out = np.flatnonzero((c2 > 1.0) | (c2 < -1.0))
    if len(out):
        i = int(out[0])
        raise InputError("path", f"t = {t[i]:.4g} s", f"leaves the workspace at {p[i].round(4).tolist()} m")
    th = inverse_kinematics(lengths, p, elbow=elbow)
    s2 = np.sin(th[:, 1])
    sing = np.flatnonzero(np.abs(s2) < singular_margin)
    if len(sing):
        i = int(sing[0])
        kind = "fully-stretched" if np.cos(th[i, 1]) > 0 else "folded"
        raise InputError("path", f"t = {t[i]:.4g} s", f"passes through the {kind} singularity (|sin theta2| = {abs(s2[i]):.3g} < {singular_margin})")
    c1, s1 = np.cos(th[:, 0]), np.sin(th[:, 0])
    c12, s12 = np.cos(th.sum(1)), np.sin(th.sum(1))
    J = np.empty((len(t), 2, 2))
    J[:, 0, 0] = -l1 * s1 - l2 * s12
    J[:, 0, 1] = -l2 * s12
    J[:, 1, 0] = l1 * c1 + l2 * c12
    J[:, 1, 1] = l2 * c12
    thd = np.linalg.solve(J, v[..., None])[..., 0]
    w1, w12 = thd[:, 0], thd.sum(1)
    Jd_thd = np.stack([-l1 * c1 * w1**2 - l2 * c12 * w12**2, -l1 * s1 * w1**2 - l2 * s12 * w12**2], axis=1)
    thdd = np.linalg.solve(J, (a - Jd_thd)[..., None])[..., 0]
    return th, thd, thdd
