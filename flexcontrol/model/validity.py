"""Where a model of the arm stays valid: positive definiteness of B along deflections.

:func:`definite_range` finds, at a given elbow angle, the largest tip deflection of one link
(deflecting one of its modes, the other coordinates at rest) for which the inertia matrix stays
positive definite. For the explicit model (B truncated to first order) the range is finite;
for the exact model it is not (B is a Gram matrix of the velocity field).

Examples
--------
>>> from flexcontrol import Arm
>>> lo, hi = definite_range(Arm.from_preset(), 1.5)
>>> 0.05 < hi < 0.2 and lo < 0
True
>>> definite_range(Arm.from_preset(model="exact"), 1.5)
(-inf, inf)
"""

from __future__ import annotations

import math

import numpy as np

from flexcontrol.checks import integer
from flexcontrol.errors import InputError

__all__ = ["definite_range", "smallest_eigenvalue", "scaled_smallest_eigenvalue", "is_definite", "PD_TOLERANCE",
           "state_defect", "DEFECTS"]

#: The defects :func:`state_defect` reports, in the order it checks them (the compiled driver,
#: ``driver.c``, checks the same in the same order: its codes NONFINITE, JOINT_LIMIT, DEFLECTION,
#: NOT_PD).
DEFECTS = ("non-finite", "joint-limit", "deflection", "not-definite")

#: B counts as positive definite when its diagonally scaled form S B S (S = diag(B)^-1/2, unit
#: diagonal) has its smallest eigenvalue above this (``FC_PD_TOL`` of the compiled driver): nearer
#: to singular, accelerations lose more than half of a double's digits.
PD_TOLERANCE = 1e-8


def smallest_eigenvalue(arm, q) -> float:
    """Smallest eigenvalue of B(q) (kg m^2 scale, mixed units), for one state."""
    return float(np.linalg.eigvalsh(arm.mass_matrix(np.asarray(q, dtype=float)))[0])


def scaled_smallest_eigenvalue(B) -> float:
    """Smallest eigenvalue of ``S B S`` with ``S = diag(B)^-1/2`` (dimensionless); -inf if a
    diagonal entry is not positive."""
    B = np.asarray(B, dtype=float)
    d = np.diag(B)
    if not np.all(d > 0):
        return -math.inf
    s = 1.0 / np.sqrt(d)
    return float(np.linalg.eigvalsh(B * s[:, None] * s[None, :])[0])


def is_definite(B) -> bool:
    """True if ``B`` is positive definite in the sense of :data:`PD_TOLERANCE`."""
    return scaled_smallest_eigenvalue(B) > PD_TOLERANCE


def definite_range(arm, theta2: float, *, link: int = 1, mode: int = 1, reach: float = 1.0,
                   points: int = 200) -> tuple[float, float]:
    """Tip deflections (m) of ``link`` between which B stays positive definite.

    The deflection is that of mode ``mode`` of ``link`` alone at elbow angle ``theta2`` (rad),
    other coordinates zero (B does not depend on theta1). The interval is scanned up to
    ``reach`` times the link length each way and its ends refined by bisection to 1e-6 of the
    length; an end not reached is infinite. The ends are where the smallest eigenvalue of B
    reaches zero; the simulator stops marginally inside them (:data:`PD_TOLERANCE`).

    Returns
    -------
    tuple of float
        ``(lower, upper)``, m: ``lower < 0 < upper``.
    """
    link = integer("link", link, low=1, high=2)
    n1, n2 = arm.modes[0].n, arm.modes[1].n
    mode = integer("mode", mode, low=1, high=(n1, n2)[link - 1])
    if not math.isfinite(theta2):
        raise InputError("theta2", theta2, "must be a finite angle in rad")
    modes = arm.modes[link - 1]
    idx = 2 + (mode - 1) + (n1 if link == 2 else 0)
    per_m = float(modes.phi_e[mode - 1])  # tip deflection per unit modal coordinate
    length = modes.length

    def q_at(w):
        q = np.zeros(arm.nq)
        q[1] = theta2
        q[idx] = w / per_m
        return q

    def ok(w):
        return smallest_eigenvalue(arm, q_at(w)) > 0.0

    ends = []
    for sign in (-1.0, 1.0):
        ws = sign * np.linspace(0.0, reach * length, points + 1)[1:]
        lam = np.linalg.eigvalsh(arm.mass_matrix(np.array([q_at(w) for w in ws])))[:, 0]
        bad = np.nonzero(lam <= 0.0)[0]
        if not len(bad):
            ends.append(sign * math.inf)
            continue
        a, b = (0.0 if bad[0] == 0 else ws[bad[0] - 1]), ws[bad[0]]
        while abs(b - a) > 1e-6 * length:
            m = 0.5 * (a + b)
            a, b = (m, b) if ok(m) else (a, m)
        ends.append(float(a))
    return ends[0], ends[1]


def state_defect(arm, q, deflection_limit, *, joint_limits: bool = False) -> tuple[str, str] | None:
    """The first defect of coordinates ``q`` against the model's validity region, or None.

    The one validity check of the Python engines (:mod:`flexcontrol.sim.engine`'s loop,
    :mod:`flexcontrol.sim.bdf`) and of :meth:`flexcontrol.model.arm.Arm.check_state`, in the
    order of :data:`DEFECTS`: finite values; the joint ranges (when ``joint_limits``); each link's
    tip deflection within ``deflection_limit`` (m, per link); B(q) positive definite in the
    sense of :data:`PD_TOLERANCE`.

    Parameters
    ----------
    arm : Arm
        The model.
    q : ndarray, shape (nq,)
        Coordinates (rad, m).
    deflection_limit : array_like, shape (2,)
        Largest tip deflection of each link, m.
    joint_limits : bool
        Check the joint ranges of ``arm.parameters.limits`` too.

    Returns
    -------
    tuple of str or None
        ``(defect, detail)``: one of :data:`DEFECTS` and a phrase for a message.
    """
    q = np.asarray(q, dtype=float)
    if not np.all(np.isfinite(q)):
        return "non-finite", "q has non-finite entries"
    if joint_limits:
        lim = arm.parameters.limits
        for i, (lo, hi) in enumerate((lim.theta1, lim.theta2)):
            if not lo <= q[i] <= hi:
                return "joint-limit", f"theta{i + 1} = {q[i]:.6g} rad is outside [{lo:g}, {hi:g}] rad"
    w = np.abs(arm.tip_deflections(q))
    lim_m = np.asarray(deflection_limit, dtype=float)
    if np.any(w > lim_m):
        i = int(np.argmax(w / lim_m))
        return "deflection", f"tip deflection of link {i + 1} is {w[i]:.4g} m, above {lim_m[i]:.4g} m"
    lam = scaled_smallest_eigenvalue(arm.mass_matrix(q))
    if not lam > PD_TOLERANCE:
        return "not-definite", (f"B(q) is not positive definite at q (smallest eigenvalue of the diagonally scaled "
                                f"B {lam:.3g} <= {PD_TOLERANCE:g}, {arm.model} model)")
    return None
