"""Modal analysis of the linearised arm: natural frequencies and damping over configurations.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.linear.modal import modal_analysis
>>> r = modal_analysis(Arm.from_preset(), [0.0], joints="pinned")
>>> r.frequencies_hz.shape
(1, 4)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.linear.system import check_arm, check_configuration
from flexcontrol.model.arm import Arm

__all__ = ["ModalResult", "modal_analysis", "ModalControllability", "modal_controllability", "joint_effective_inertia"]

_JOINT_MODES = ("pinned", "clamped")

def _pair_modes(eigs: np.ndarray, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    """Group 2 n eigenvalues into n second-order modes (natural frequency rad/s, damping ratio).

    Complex-conjugate pairs give one mode each; real eigenvalues are paired in order of
    magnitude so that ``(s - l1)(s - l2) = s^2 + 2 zeta w s + w^2``.
    """
    scale = max(1.0, float(np.max(np.abs(eigs))))
    tol = 1e-9 * scale
    cplx = eigs[eigs.imag > tol]
    real = np.sort(eigs[np.abs(eigs.imag) <= tol].real)
    real = real[np.argsort(np.abs(real))]
    wn = list(np.abs(cplx))
    zeta = list(-cplx.real / np.abs(cplx))
    for k in range(0, len(real) - 1, 2):
        a, b = real[k], real[k + 1]
        w = math.sqrt(max(a * b, 0.0))
        wn.append(w)
        zeta.append(-(a + b) / (2 * w) if w > 0 else math.inf)
    order = np.argsort(wn)
    wn, zeta = np.asarray(wn)[order], np.asarray(zeta)[order]
    if len(wn) != n_modes:
        raise InputError("joints", n_modes, f"gave {len(wn)} modes instead of the expected count")
    return wn, zeta


@dataclass(frozen=True, eq=False)
class ModalResult:
    """Natural frequencies and damping ratios of the linearised arm over a grid of elbow angles.

    Attributes
    ----------
    theta2 : ndarray, shape (n,)
        Elbow angles of the grid, rad.
    joints : str
        ``"pinned"`` (free joints, zero torque), ``"clamped"`` (joints locked) or ``"pd"``.
    frequencies_hz : ndarray, shape (n, n_modes)
        Undamped natural frequencies, Hz, ascending per configuration.
    damping : ndarray, shape (n, n_modes)
        Damping ratios (dimensionless).
    eigenvalues : ndarray, shape (n, 2 n_modes)
        The eigenvalues the modes come from, 1/s.
    gains : tuple of float or None
        (kp N m/rad, kd N m s/rad) for ``"pd"``.
    """

    theta2: np.ndarray
    joints: str
    frequencies_hz: np.ndarray
    damping: np.ndarray
    eigenvalues: np.ndarray
    gains: tuple[float, float] | None = None
    success: bool = True
    message: str = ""

    def __post_init__(self):
        for name in ("theta2", "frequencies_hz", "damping", "eigenvalues"):
            a = np.array(getattr(self, name))
            a.setflags(write=False)
            object.__setattr__(self, name, a)


def _joint_option(joints):
    if isinstance(joints, str):
        if joints not in _JOINT_MODES:
            raise InputError("joints", joints, "must be 'pinned', 'clamped' or ('pd', kp, kd)")
        return joints, None
    if isinstance(joints, (tuple, list)) and len(joints) == 3 and joints[0] == "pd":
        kp, kd = joints[1], joints[2]
        for nm, v in (("kp", kp), ("kd", kd)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InputError(f"joints.{nm}", v, "must be a finite gain >= 0")
        if kp <= 0:
            raise InputError("joints.kp", kp, "must be > 0 (N m/rad) for a PD joint")
        return "pd", (float(kp), float(kd))
    raise InputError("joints", joints, "must be 'pinned', 'clamped' or ('pd', kp, kd)")


def _second_order(M, Cd, K):
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ Cd]])
    return np.linalg.eigvals(A)


def modal_analysis(arm: Arm, theta2_grid, *, joints="pinned", theta1: float = 0.0) -> ModalResult:
    """Natural frequencies and damping of the arm over elbow angles.

    The arm is linearised about rest at each ``(theta1, theta2)``; ``B(theta)`` is the inertia
    matrix there, K and D the modal stiffness and damping.

    * ``"pinned"``: joints free (zero torque). The rigid motion is condensed out, so the
      flexible modes solve ``(B_dd - B_dt B_tt^-1 B_td) ddelta + D_d ddelta + K_d delta = 0``.
    * ``"clamped"``: joints locked, ``B_dd ddelta + D_d ddelta + K_d delta = 0``: the generalised
      eigenproblem of the deflection block of B(theta) and K.
    * ``("pd", kp, kd)``: joint PD ``tau_i = -kp theta_i - kd theta_i_dot`` (N m/rad, N m s/rad);
      all ``nq`` modes, rigid ones included.

    Parameters
    ----------
    arm : Arm
        The arm.
    theta2_grid : array_like
        Elbow angles, rad, inside ``arm.parameters.limits.theta2``.
    joints : str or tuple
        Joint condition (see above).
    theta1 : float
        Shoulder angle, rad (the dynamics do not depend on it; kept for the range check).

    Returns
    -------
    ModalResult

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> r = modal_analysis(Arm.from_preset(), [0.0, 0.5], joints="clamped")
    >>> r.frequencies_hz.shape
    (2, 4)
    >>> bool(r.frequencies_hz[0, 0] > 0)
    True
    """
    check_arm(arm)
    kind, gains = _joint_option(joints)
    try:
        grid = np.atleast_1d(np.asarray(theta2_grid, dtype=float))
    except (TypeError, ValueError):
        raise InputError("theta2_grid", theta2_grid, "must be elbow angles in rad") from None
    if grid.ndim != 1 or grid.size == 0:
        raise InputError("theta2_grid", theta2_grid, "must be a non-empty 1-D sequence of angles in rad")
    nq = arm.nq
    K = arm.stiffness_matrix
    Dm = arm.damping_matrix
    fr, zs, es = [], [], []
    for k, th2 in enumerate(grid):
        try:
            check_configuration(arm, (theta1, th2))
        except InputError as err:
            name = "theta1" if err.field == "theta[0]" else f"theta2_grid[{k}]"
            raise InputError(name, err.value, err.reason) from None
        q = np.zeros(nq)
        q[:2] = theta1, th2
        B = arm.mass_matrix(q)
        if kind == "clamped":
            M, Cd, Ks, n = B[2:, 2:], Dm[2:, 2:], K[2:, 2:], nq - 2
        elif kind == "pinned":
            M = B[2:, 2:] - B[2:, :2] @ np.linalg.solve(B[:2, :2], B[:2, 2:])
            Cd, Ks, n = Dm[2:, 2:], K[2:, 2:], nq - 2
        else:
            kp, kd = gains
            Ks = K.copy()
            Cd = Dm.copy()
            Ks[0, 0] = Ks[1, 1] = kp
            Cd[0, 0] = Cd[1, 1] = kd
            M, n = B, nq
        eig = _second_order(M, Cd, Ks)
        wn, zeta = _pair_modes(eig, n)
        fr.append(wn / (2 * math.pi))
        zs.append(zeta)
        es.append(eig[np.argsort(np.abs(eig))])
    return ModalResult(theta2=grid, joints=kind, frequencies_hz=np.array(fr), damping=np.array(zs),
                       eigenvalues=np.array(es), gains=gains, success=True,
                       message=f"{len(grid)} configurations, {kind} joints")


@dataclass(frozen=True, eq=False)
class ModalControllability:
    """How strongly the joint torques reach each flexible mode at one configuration.

    The modes are the pinned (free-joint) modes of ``K phi = w^2 B(theta) phi``, mass-normalised
    (``phi^T B phi = 1``). The torques enter the joint coordinates only, so the modal input vector
    of mode k is ``b_k = phi_k[:2]`` (1/sqrt(kg m^2)), and a collocated joint-rate gain
    ``kd`` (N m s/rad) on both joints adds, to first order, the damping ratio
    ``kd |b_k|^2 / (2 w_k)`` to mode k. :attr:`damping_per_gain` is that ratio per unit gain.

    Attributes
    ----------
    theta : ndarray, shape (2,)
        Configuration, rad.
    frequencies_hz : ndarray, shape (n_flex,)
        Pinned flexible frequencies, Hz, ascending.
    participation : ndarray, shape (n_flex, 2)
        ``b_k``: the joint components of the mass-normalised modes, 1/sqrt(kg m^2).
    damping_per_gain : ndarray, shape (n_flex,)
        ``|b_k|^2 / (2 w_k)``, damping ratio per N m s/rad of collocated rate gain.
    reference_gain : ndarray, shape (2,)
        Bounded rate gain per joint (N m s/rad): the smaller of ``J_hf,i * rate / 4``, with
        ``J_hf,i`` the smallest inertia joint i sees (:func:`joint_effective_inertia`) -- a rate
        loop on that inertia sampled at ``rate`` keeps a gain margin of 2 and tolerates a sample
        of delay below it -- and ``B_ii w_1 / 2`` (half the rate gain that critically damps the
        joint's rigid inertia at the first flexible frequency ``w_1``: beyond it the joint is
        clamped rather than damped, and the first-order estimate no longer holds).
    achievable_damping : ndarray, shape (n_flex,)
        ``sum_i reference_gain_i b_k,i^2 / (2 w_k)``: the damping ratio the bounded collocated
        rate gains give mode k (first order).
    controllable : ndarray of bool
        ``achievable_damping >= target_damping``. The other modes are left alone by a
        bounded-gain design (reported).
    target_damping : float
        The damping ratio asked of controllable modes.
    """

    theta: np.ndarray
    frequencies_hz: np.ndarray
    participation: np.ndarray
    damping_per_gain: np.ndarray
    reference_gain: np.ndarray
    achievable_damping: np.ndarray
    controllable: np.ndarray
    target_damping: float

    def summary(self) -> str:
        """One line per mode: frequency, damping per gain, controllable or left alone."""
        return "; ".join(f"{f:.3g} Hz: zeta up to {g:.2g} ({'controllable' if c else 'left alone'})"
                         for f, g, c in zip(self.frequencies_hz, self.achievable_damping, self.controllable))


def joint_effective_inertia(arm: Arm, theta=(0.0, 0.0)) -> np.ndarray:
    """Smallest inertia each joint sees over the modelled modes, kg m^2: ``1 / max_k b_k,i^2``.

    Rigid and flexible modes both count; a joint whose torque drives a stiff local mode (the
    elbow of a light link behind a heavy hub) sees a very small inertia at high frequency, which
    bounds the rate gain a sampled loop can apply to it.
    """
    from scipy.linalg import eigh

    check_arm(arm)
    th = check_configuration(arm, theta)
    q = np.zeros(arm.nq)
    q[:2] = th
    _, Phi = eigh(arm.stiffness_matrix, arm.mass_matrix(q))
    return 1.0 / np.max(Phi[:2] ** 2, axis=1)


def modal_controllability(arm: Arm, theta=(0.0, 0.0), *, rate: float = 1000.0,
                          target_damping: float = 0.05) -> ModalControllability:
    """Controllability measure of every flexible mode from the joint torques (see the class).

    Parameters
    ----------
    arm : Arm
        The arm.
    theta : (float, float)
        Configuration, rad.
    rate : float
        Controller rate, Hz (bounds the rate gains).
    target_damping : float
        Damping ratio a controllable mode must be able to reach with the bounded gains.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> mc = modal_controllability(Arm.from_preset(), (0.5, 0.5))
    >>> mc.frequencies_hz.round(2).tolist(), mc.controllable.tolist()
    ([1.42, 2.61, 16.08, 29.28], [True, False, False, True])
    """
    from scipy.linalg import eigh

    check_arm(arm)
    th = check_configuration(arm, theta)
    for name, v in (("rate", rate), ("target_damping", target_damping)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise InputError(name, v, "must be a finite number > 0")
    q = np.zeros(arm.nq)
    q[:2] = th
    w2, Phi = eigh(arm.stiffness_matrix, arm.mass_matrix(q))
    flex = w2 > 1e-9 * max(1.0, float(np.max(w2)))
    w = np.sqrt(w2[flex])
    b = Phi[:2, flex].T
    per_gain = np.sum(b ** 2, axis=1) / (2.0 * w)
    w1 = float(np.min(w))
    kd = np.minimum(1.0 / np.max(Phi[:2] ** 2, axis=1) * rate / 4.0, np.diag(arm.mass_matrix(q))[:2] * w1 / 2.0)
    achievable = (b ** 2 @ kd) / (2.0 * w)
    return ModalControllability(theta=th, frequencies_hz=w / (2 * math.pi), participation=b,
                                damping_per_gain=per_gain, reference_gain=kd, achievable_damping=achievable,
                                controllable=achievable >= target_damping, target_damping=float(target_damping))
