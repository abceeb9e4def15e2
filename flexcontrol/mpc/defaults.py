"""Default MPC weights and set-point motion, consistent with the default LQR.

The default MPC is the default discrete LQR of :func:`flexcontrol.design.lqr.design_lqr` made
constraint-aware: the same stage weights ``Q, R`` (tip error, joint error, kinetic energy, torque
scaled by the joint inertias; the kinetic weight chosen by the same damping rule at the MPC
rate), no torque-rate weight, and the terminal weight from the discrete Riccati equation of the
same sampled model (:class:`~flexcontrol.mpc.problem.MPCProblem`), so that with no active
constraint the MPC applies the DLQR's torques at that rate. The joint reference moves along the
LQR's set-point transition (:func:`flexcontrol.design.setpoint.resolve_transition`), which
spreads a step over about two periods of the lowest flexible mode: a short horizon tracking the
step itself is greedy and leaves the arm slow to settle.

Examples
--------
>>> from flexcontrol import Arm
>>> w, tr = lqr_defaults(Arm.from_preset(), target=(0.5, 0.5), rate=100.0)
>>> w.state.shape, round(float(w.torque[1, 1]), 1), tr.profile
((12, 12), 24.0, 'quintic')
"""

from __future__ import annotations

import numpy as np

from flexcontrol.mpc.weights import MPCWeights
from flexcontrol.errors import InputError

__all__ = ["lqr_defaults", "fit_transition"]


def lqr_defaults(arm, *, target, rate: float, transition="auto"):
    """``(MPCWeights, SetpointTransition or None)`` of the default DLQR at ``rate`` for ``target``.

    Parameters
    ----------
    arm : Arm
        The design model.
    target : (float, float)
        Joint target, rad (also the design configuration).
    rate : float
        Controller rate, Hz.
    transition : "auto", SetpointTransition or None
        Set-point motion; ``"auto"`` the LQR's rule (calibrated with its gain at ``rate``).

    Returns
    -------
    (MPCWeights, SetpointTransition or None)
        ``state`` = the LQR's ``Q`` (1/rad^2, 1/m^2, 1/J), ``torque`` = its ``R`` (1/(N m)^2),
        ``torque_rate`` = 0.
    """
    from flexcontrol.design.lqr import KINETIC_WEIGHTS, default_weights, design_lqr
    from flexcontrol.design.setpoint import resolve_transition

    from flexcontrol.linear.system import check_configuration

    th = tuple(float(v) for v in check_configuration(arm, target, field_name="target"))
    d = design_lqr(arm, theta_ref=th, discrete=True, rate=rate, transition=None)
    chosen = np.asarray(d.info["Q"], dtype=float)
    Q, R = default_weights(arm, th, kinetic_weight=KINETIC_WEIGHTS[-1])
    for kw in KINETIC_WEIGHTS:       # the kinetic weight the LQR's damping rule kept
        Qk, Rk = default_weights(arm, th, kinetic_weight=kw)
        if np.allclose(np.diag(Qk), chosen, rtol=1e-9, atol=0.0):
            Q, R = Qk, Rk
            break
    tr = resolve_transition(arm, np.asarray(th), transition, gain=d.gain, rate=rate)
    return MPCWeights(state=Q, torque=R, torque_rate=0.0), tr


def fit_transition(transition, modal_deflection=None, deflection=None, *, margin: float = 1.0):
    """The calibrated ``transition`` with its deflection allowance lowered to the bounds (m)
    divided by ``margin`` (>= 1).

    A transition calibrated with ``deflection_per_rad`` stretches a move whose predicted peak
    tip deflection exceeds its allowance (:class:`~flexcontrol.design.setpoint.SetpointTransition`).
    With a per-link bound on the tip deflection or on each mode's peak deflection (m, per link;
    None: no bound) tighter than that allowance, the allowance becomes the bound, so that the
    reference itself respects it and the bound is not fighting the move (the tip deflection
    stands for the mode peaks: on a slender link the first mode carries nearly all of it).
    Other transitions are returned unchanged.

    Examples
    --------
    >>> from flexcontrol.design.setpoint import SetpointTransition
    >>> tr = SetpointTransition(duration=1.0, deflection_per_rad=((0.1, 0.0), (0.0, 0.0)),
    ...                         allowed_deflection=(0.1, 0.1))
    >>> round(fit_transition(tr, (0.025, 0.1)).duration_for((1.0, 0.0)), 6)
    2.0
    """
    from dataclasses import replace

    if transition is None or getattr(transition, "allowed_deflection", None) is None:
        return transition
    allowed = np.asarray(transition.allowed_deflection, dtype=float)
    for name, b in (("modal_deflection", modal_deflection), ("deflection", deflection)):
        if b is None or isinstance(b, str):
            continue
        b = np.broadcast_to(np.asarray(b, dtype=float), (2,))
        if not np.all(np.isfinite(b) & (b > 0)):
            raise InputError(name, b.tolist(), "must be two bounds > 0 in m")
        allowed = np.minimum(allowed, b / float(margin))
    return replace(transition, allowed_deflection=tuple(float(v) for v in allowed))
