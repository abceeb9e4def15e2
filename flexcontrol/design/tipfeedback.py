"""Tip-oriented feedback on a redefined output that is minimum phase by construction.

The joint torques reach the tip through a non-minimum-phase channel (right-half-plane zeros,
:func:`~flexcontrol.linear.zeros.tip_zeros`): high-gain tip feedback is unstable. The
redefined output of Wang & Vidyasagar ("Passive control of a stiff flexible link", Int. J.
Robotics Research 11(6), 1992; "Transfer functions for a single flexible link", IJRR 10(5), 1991)
and De Luca & Lanari ("Achieving minimum phase behavior in a one-link flexible arm", Proc.
Int. Symp. Intelligent Robotics, 1991) is, per link,

    y_i = theta_i + alpha w_i(L_i) / L_i,

the joint angle plus ``alpha`` times the link's tip deflection angle: ``alpha = 1`` is the tip
angle seen from the joint (non-minimum phase), ``alpha = 0`` the joint, ``alpha = -1`` the
*reflected tip* (the tip mirrored about the undeflected link), which is passive (minimum phase)
by construction. The zeros move continuously with ``alpha``; :func:`critical_alpha` finds the
largest ``alpha`` that keeps every transmission zero of the torque-to-``y`` channel in the left
half plane, and the default design uses ``alpha`` 20 % of the way from it back towards -1, so
that the output is as close to the tip as the zeros allow, with a margin.

The feedback is a PD on ``y`` (a static state feedback), with gains tuned by the rule of
:func:`~flexcontrol.design.pd.tune_pd` and the same robustness checks.

Examples
--------
>>> from flexcontrol import Arm
>>> d = design_redefined_output(Arm.from_preset(), theta_ref=(0.5, 0.5))
>>> d.stable, d.info["minimum_phase"], -1.0 <= d.info["alpha"] < d.info["alpha_critical"]
(True, True, True)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from flexcontrol.design.base import DEFAULT_RATE, Design, _setup, _static_design
from flexcontrol.design.pd import _pd_gain, tune_pd
from flexcontrol.design.setpoint import resolve_transition
from flexcontrol.errors import InputError
from flexcontrol.linear.system import linearize_matrices
from flexcontrol.linear.zeros import invariant_zeros

__all__ = ["redefined_output_matrix", "critical_alpha", "design_redefined_output"]


def redefined_output_matrix(arm, alpha) -> np.ndarray:
    """``C`` (2 x nq) of ``y_i = theta_i + alpha_i phi_e,i . delta_i / L_i`` (rad)."""
    a = np.broadcast_to(np.asarray(alpha, dtype=float), (2,))
    n1 = arm.modes[0].n
    C = np.eye(2, arm.nq)
    C[0, 2:2 + n1] = a[0] * np.asarray(arm.modes[0].phi_e) / arm.lengths[0]
    C[1, 2 + n1:] = a[1] * np.asarray(arm.modes[1].phi_e) / arm.lengths[1]
    return C


def _rhp_zeros(lm, C) -> np.ndarray:
    """Right-half-plane transmission zeros of torque -> y (1/s).

    Without structural damping the zeros of a collocated-like output sit on the imaginary axis;
    a real part within 1e-6 of the zero's magnitude is rounding, not a right-half-plane zero,
    and zeros beyond 1e6 1/s are the pencil's numerical infinity.
    """
    nq = C.shape[1]
    Cx = np.hstack([C, np.zeros((2, nq))])
    z = np.asarray(invariant_zeros(lm.A, lm.B, Cx, np.zeros((2, 2))), dtype=complex)
    z = z[np.abs(z) < 1e6]
    return z[np.real(z) > 1e-6 * np.maximum(np.abs(z), 1.0)]


def critical_alpha(arm, theta=(0.0, 0.0), *, step: float = 0.01) -> float:
    """Largest ``alpha`` in [-1, 1] (a grid of ``step``) for which torque -> y is minimum phase.

    Raises
    ------
    InputError
        If even the reflected tip (``alpha = -1``) has a right-half-plane zero.
    """
    lm = linearize_matrices(arm, theta)
    best = None
    for a in np.arange(-1.0, 1.0 + step / 2, step):
        if _rhp_zeros(lm, redefined_output_matrix(arm, a)).size:
            break
        best = float(a)
    if best is None:
        raise InputError("alpha", -1.0, "the reflected tip is not minimum phase at this configuration")
    return best


def design_redefined_output(arm, *, theta_ref=(0.0, 0.0), theta=None, alpha=None, kp=None, kd=None,
                            transition="auto", rate: float = DEFAULT_RATE) -> Design:
    """PD on the redefined output ``y = theta + alpha w(L)/L`` (per link), minimum phase.

    Parameters
    ----------
    arm : Arm
        The design model.
    theta_ref : (float, float)
        Joint set-point, rad (``y_ref = theta_ref``: no deflection at rest).
    theta : (float, float), optional
        Design configuration, rad (default ``theta_ref``).
    alpha : float, optional
        Output parameter (default: 20 % of the way from :func:`critical_alpha` towards -1). An
        ``alpha`` whose channel has a right-half-plane zero is refused.
    kp, kd : (float, float), optional
        PD gains on ``y`` (N m/rad, N m s/rad); default :func:`~flexcontrol.design.pd.tune_pd`.
    transition : "auto", SetpointTransition or None
        Set-point transition.
    rate : float
        Controller rate, Hz.

    Returns
    -------
    Design
        ``info`` has ``alpha``, ``alpha_critical``, the right-half-plane zeros (none) and the gains.
    """
    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    a_crit = critical_alpha(arm, th)
    a = a_crit - 0.2 * (a_crit + 1.0) if alpha is None else float(alpha)
    if not (math.isfinite(a) and -1.0 <= a <= 1.0):
        raise InputError("alpha", alpha, "must lie in [-1, 1]")
    C = redefined_output_matrix(arm, a)
    rhp = _rhp_zeros(linearize_matrices(arm, th), C)
    if rhp.size:
        raise InputError("alpha", a, f"gives right-half-plane zeros {np.round(rhp, 3).tolist()} 1/s (critical {a_crit:.2f})")
    info: dict[str, Any] = {"rule": "given"}
    if kp is None and kd is None:
        kp, kd, tuned = tune_pd(arm, th, rate=rate, output=C)
        info = {"rule": "tuned", **tuned}
    elif kp is None or kd is None:
        raise InputError("kp" if kp is None else "kd", None, "must be given together with the other gain (or neither)")
    K = _pd_gain(arm.nq, np.broadcast_to(kp, (2,)), np.broadcast_to(kd, (2,)), C)
    tr = resolve_transition(arm, th, transition, gain=K, rate=rate)
    info.update(alpha=a, alpha_critical=a_crit, minimum_phase=True, kp=np.ravel(kp).tolist(),
                kd=np.ravel(kd).tolist(), transition_s=None if tr is None else tr.total_time)
    d = _static_design("redefined-output", arm, th, th_ref, rate, K, discrete=False, info=info, transition=tr)
    return d
