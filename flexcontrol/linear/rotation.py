"""The arm about a steady rotation: a relative equilibrium at shoulder rate ``omega``.

The shoulder turns at a constant rate ``omega`` (rad/s) with the elbow held at ``theta2`` (the
joints follow a prescribed motion, as a spin-up beam's hub does, or as a stiff joint servo
holds them). The deflections settle at the centrifugal static deflection ``delta*`` that solves
the deflection rows of the equations of motion with ``qdd = 0``, ``qd = (omega, 0, 0, ...)``:

    h_d(q*, qd*) + K_d delta* = 0.

Small deflection motions about it obey

    B_dd(q*) dd'' + (D_d + dh_d/d delta') dd' + (K_d + dh_d/d delta) dd = 0,

where ``dh_d/d delta'`` holds the gyroscopic (Coriolis) coupling and ``dh_d/d delta`` the
centrifugal softening and, in the model with the links' axial shortening, their stiffening. The
model without shortening (``"exact-no-shortening"``, the explicit model) loses its first
flexible frequency as the rate grows and turns unstable (a real eigenvalue: the spun link
buckles outward, which a real link does not); the model with it keeps it rising.

Examples
--------
>>> from flexcontrol import Arm
>>> r = rotating_frequencies(Arm.from_preset(model="exact"), [0.0, 3.0])
>>> bool(r.frequencies_hz[1, 0] > r.frequencies_hz[0, 0]), bool(r.stable.all())
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexcontrol.checks import finite_vector
from flexcontrol.errors import FlexcontrolError, InputError
from flexcontrol.linear.modal import _pair_modes
from flexcontrol.linear.system import check_arm

__all__ = ["RotationResult", "steady_rotation", "rotating_frequencies"]


@dataclass(frozen=True, eq=False)
class RotationResult:
    """Flexible frequencies of the arm about steady rotations.

    Attributes
    ----------
    omega : ndarray, shape (n,)
        Shoulder rates, rad/s.
    theta2 : float
        Elbow angle, rad.
    frequencies_hz : ndarray, shape (n, nq - 2)
        Natural frequencies of the deflection motion about each rotation, Hz, ascending (the
        magnitude of each eigenvalue pair; a divergence pair has its geometric mean).
    growth : ndarray, shape (n,)
        Largest real part of the eigenvalues, 1/s (above zero: unstable).
    deflection : ndarray, shape (n, nq - 2)
        The centrifugal static deflections delta*, m.
    stable : ndarray of bool, shape (n,)
        ``growth <= 1e-9 * (largest |eigenvalue|)`` (undamped modes sit on the axis).
    model : str
        The arm's model kind.
    """

    omega: np.ndarray
    theta2: float
    frequencies_hz: np.ndarray
    growth: np.ndarray
    deflection: np.ndarray
    stable: np.ndarray
    model: str


def _functions(arm):
    import casadi as ca

    nq = arm.nq
    q, qd = ca.SX.sym("q", nq), ca.SX.sym("qd", nq)
    B, h, _ = arm.symbolic(q, qd)
    hd = h[2:]
    return ca.Function("rot", [q, qd], [hd, B[2:, 2:], ca.jacobian(hd, q)[:, 2:], ca.jacobian(hd, qd)[:, 2:]])


def steady_rotation(arm, omega: float, theta2: float = 0.0, *, fn=None) -> np.ndarray:
    """The state ``x* = (0, theta2, delta*, omega, 0, 0...)`` of the steady rotation (rad, m, rad/s).

    ``delta*`` solves ``h_d + K_d delta = 0`` by Newton's method from the undeformed arm.

    Raises
    ------
    FlexcontrolError
        If Newton's method does not converge (no steady deflection near the undeformed arm,
        e.g. a model past its divergence rate).
    """
    arm = check_arm(arm)
    if isinstance(omega, bool) or not isinstance(omega, (int, float)) or not math.isfinite(omega):
        raise InputError("omega", omega, "must be a finite shoulder rate in rad/s")
    f = _functions(arm) if fn is None else fn
    nq = arm.nq
    K = np.diag(arm.stiffness_matrix)[2:]
    q = np.zeros(nq)
    q[1] = float(theta2)
    qd = np.zeros(nq)
    qd[0] = float(omega)
    scale = max(float(np.max(K)), 1.0)
    for _ in range(50):
        hd, _, dhdq, _ = (np.asarray(v) for v in f(q, qd))
        r = hd.ravel() + K * q[2:]
        if np.max(np.abs(r)) <= 1e-13 * scale * max(1.0, float(np.max(np.abs(q[2:])))):
            return np.concatenate([q, qd])
        q[2:] -= np.linalg.solve(dhdq + np.diag(K), r)
        if not np.all(np.isfinite(q)):
            break
    raise FlexcontrolError(f"steady rotation at omega = {omega:g} rad/s: no steady deflection found "
                           f"({arm.model} model)")


def rotating_frequencies(arm, omegas, theta2: float = 0.0) -> RotationResult:
    """Flexible frequencies and growth rates of the deflection motion about steady rotations.

    Parameters
    ----------
    arm : Arm
        Any model kind.
    omegas : array_like
        Shoulder rates, rad/s.
    theta2 : float
        Elbow angle, rad (0: the straight arm).

    Returns
    -------
    RotationResult
        A rate at which no steady deflection exists has NaN frequencies and growth and
        ``stable`` False.
    """
    arm = check_arm(arm)
    om = np.atleast_1d(np.asarray(omegas, dtype=float)).ravel() if np.ndim(omegas) <= 1 else None
    om = finite_vector("omegas", omegas, 0 if om is None else len(om))
    f = _functions(arm)
    nd = arm.nq - 2
    K = np.diag(arm.stiffness_matrix)[2:]
    D = np.diag(arm.damping_matrix)[2:]
    freqs, growth, defl, stable = [], [], [], []
    for w in om:
        try:
            x = steady_rotation(arm, float(w), theta2, fn=f)
        except FlexcontrolError:
            freqs.append(np.full(nd, np.nan)), growth.append(np.nan), defl.append(np.full(nd, np.nan))
            stable.append(False)
            continue
        _, M, dq, dqd = (np.asarray(v) for v in f(x[:arm.nq], x[arm.nq:]))
        A = np.block([[np.zeros((nd, nd)), np.eye(nd)],
                      [-np.linalg.solve(M, dq + np.diag(K)), -np.linalg.solve(M, dqd + np.diag(D))]])
        eig = np.linalg.eigvals(A)
        g = float(np.max(eig.real))
        try:
            wn, _ = _pair_modes(eig, nd)
        except InputError:
            wn = np.sort(np.abs(eig))[::2][:nd]
        freqs.append(np.asarray(wn) / (2 * math.pi)), growth.append(g), defl.append(x[2:arm.nq])
        stable.append(g <= 1e-9 * max(1.0, float(np.max(np.abs(eig)))))
    return RotationResult(omega=om, theta2=float(theta2), frequencies_hz=np.array(freqs), growth=np.array(growth),
                          deflection=np.array(defl), stable=np.array(stable), model=arm.model)
