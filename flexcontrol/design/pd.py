"""Collocated joint PD, with gains tuned by rule.

The default gains come from :func:`tune_pd`: a coordinate search over the four gains (on
log-spaced grids scaled by each joint's inertia and the first flexible frequency) that
maximises the slowest decay rate of the sampled closed loop, among gains that keep every mode
the joints can control (:func:`~flexcontrol.linear.modal.modal_controllability`) at a damping
ratio of at least 0.05, survive one sample of extra delay, and stay stable with each torque
scaled by 1.5 and 2. Collocated rate feedback damps the first flexible modes well; the modes it
cannot reach are reported in ``info["left_alone_hz"]``.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.design.pd import design_pd
>>> d = design_pd(Arm.from_preset(), theta_ref=(0.5, 0.5))
>>> d.stable, d.info["rule"]
(True, 'tuned')
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from flexcontrol.design.base import DEFAULT_RATE, Design, LoopModel, _gain_pair, _setup, _static_design
from flexcontrol.errors import InputError
from flexcontrol.linear.modal import modal_controllability
from flexcontrol.linear.system import linearize_matrices
from flexcontrol.model.arm import Arm
from flexcontrol.sim.feedback import LinearStateFeedback

__all__ = ["design_pd", "tune_pd", "MIN_DAMPING"]

#: Smallest damping ratio a tuned design leaves on a mode it can control.
MIN_DAMPING = 0.05
#: Torque factors each channel must tolerate (upper gain margin of at least 2, no window below).
_GAIN_CHECKS = ((1.5, 1.0), (2.0, 1.0), (1.0, 1.5), (1.0, 2.0))


def _pd_gain(nq, kp, kd, output=None):
    """State gain of ``u = -diag(kp) y - diag(kd) dy/dt`` with ``y = C q`` (joints by default)."""
    C = np.eye(2, nq) if output is None else np.asarray(output, dtype=float)
    return np.hstack([np.diag(kp) @ C, np.diag(kd) @ C])


def modal_rates(z, rate, left_alone_hz):
    """(slowest decay rate 1/s, smallest damping) of the sampled poles ``z``, skipping the modes
    within 5 % of a left-alone frequency (Hz)."""
    s = np.log(np.asarray(z, dtype=complex)) * rate
    f = np.abs(s) / (2 * math.pi)
    keep = np.ones(len(s), bool)
    for fl in left_alone_hz:
        keep &= np.abs(f - fl) > 0.05 * fl
    s = s[keep]
    if s.size == 0:
        return math.inf, math.inf
    zeta = -s.real / np.maximum(np.abs(s), 1e-300)
    return float(np.min(-s.real)), float(np.min(zeta))


def _admissible(A, B, K, dt, refined=None):
    """Stable, one sample of delay, torque factors 1.5 and 2, and (with ``refined``) no
    spillover instability on the model with one more mode per link."""
    from flexcontrol.design.base import SPILLOVER_RADIUS, spillover_radius
    from flexcontrol.design.margins import closed_loop_radius, delayed_loop_radius

    loop = LoopModel(A=A, B=B, C=K, dt=dt)
    if closed_loop_radius(loop) >= 1.0 or delayed_loop_radius(loop, 1) >= 1.0:
        return False
    if not all(closed_loop_radius(loop, g) < 1.0 for g in _GAIN_CHECKS):
        return False
    return refined is None or spillover_radius(refined, K) < SPILLOVER_RADIUS


def _candidates(arm, theta, lm, rate, left, output=None):
    """Scored gain sets of the coarse grid, best first: (decay rate, min damping, kp1, kp2, kd1, kd2)."""
    q = np.zeros(arm.nq)
    q[:2] = theta
    J = np.diag(arm.mass_matrix(q))[:2]
    w1 = 2 * math.pi * float(modal_controllability(arm, theta, rate=rate).frequencies_hz[0])
    f = np.geomspace(1e-3, 10.0, 9)
    grid = [(kp1, kp2, kd1, kd2) for kp1 in J[0] * w1 ** 2 * f for kp2 in J[1] * w1 ** 2 * f
            for kd1 in J[0] * w1 * f for kd2 in J[1] * w1 * f]
    Ks = np.array([_pd_gain(arm.nq, g[:2], g[2:], output) for g in grid])
    Z = np.linalg.eigvals(lm.A[None] - lm.B[None] @ Ks)       # one batched call: the same LAPACK per matrix
    out = []
    for g, z in zip(grid, Z):
        if np.max(np.abs(z)) >= 1.0:
            continue
        sig, zmin = modal_rates(z, rate, left)
        if zmin >= MIN_DAMPING:
            out.append((sig, zmin, *g))
    return sorted(out, reverse=True)


def tune_pd(arm: Arm, theta=(0.0, 0.0), *, rate: float = DEFAULT_RATE, min_phase_margin_deg: float = 30.0,
            output=None):
    """Joint PD gains by rule (see the module docstring).

    The coarse grid (9 values per gain, log-spaced from 1e-3 to 10 times ``J_i w1^2`` and
    ``J_i w1``, with ``J_i`` the joint's rigid inertia and ``w1`` the first flexible frequency) is
    ranked by the slowest decay rate; the best gains that pass the robustness checks and have a
    phase margin of at least ``min_phase_margin_deg`` on both channels are kept. ``output``
    (2 x nq) makes it a PD on ``y = output q`` instead of the joint angles.

    Returns
    -------
    (kp, kd, info)
        Gains (N m/rad, N m s/rad, per joint) and a dict with the decay rate (1/s), smallest
        damping of the controlled modes and the left-alone frequencies (Hz).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> kp, kd, info = tune_pd(Arm.from_preset(), (0.5, 0.5))
    >>> bool(info["min_damping"] >= 0.05)
    True
    """
    key = (repr(arm.parameters), arm.model, tuple(float(v) for v in np.ravel(theta)), float(rate),
           float(min_phase_margin_deg), None if output is None else np.asarray(output, dtype=float).tobytes())
    if key not in _TUNED:      # the rule is a pure function of its arguments: tuned once per process
        if len(_TUNED) >= 64:
            _TUNED.clear()
        _TUNED[key] = _tune_pd(arm, theta, rate, min_phase_margin_deg, output)
    kp, kd, info = _TUNED[key]
    return kp.copy(), kd.copy(), {k: list(v) if isinstance(v, list) else v for k, v in info.items()}


_TUNED: dict = {}


def _tune_pd(arm: Arm, theta, rate: float, min_phase_margin_deg: float, output):
    from flexcontrol.design.base import refined_model
    from flexcontrol.design.margins import loop_margins

    lm = linearize_matrices(arm, theta, dt=1.0 / rate)
    refined = refined_model(arm, theta, rate)
    mc = modal_controllability(arm, theta, rate=rate)
    left = mc.frequencies_hz[~mc.controllable]
    for sig, zmin, kp1, kp2, kd1, kd2 in _candidates(arm, theta, lm, rate, left, output):
        K = _pd_gain(arm.nq, (kp1, kp2), (kd1, kd2), output)
        if not _admissible(lm.A, lm.B, K, 1.0 / rate, refined):
            continue
        trial = Design(name="pd", controller=LinearStateFeedback(K), gain=K, closed_loop=None, poles=np.zeros(0),
                       sampled_poles=np.zeros(0), theta=np.asarray(theta), x_ref=np.zeros(2 * arm.nq), rate=rate,
                       arm=arm, loop=LoopModel(A=lm.A, B=lm.B, C=K, dt=1.0 / rate))
        m = loop_margins(arm, trial, disk=False, peaks=False)
        if m.success and all(c.phase_margin_deg >= min_phase_margin_deg for c in m.channels.values()):
            return (np.array([kp1, kp2]), np.array([kd1, kd2]),
                    {"decay_rate_1_s": sig, "min_damping": zmin, "left_alone_hz": left.tolist()})
    raise InputError("arm", arm.parameters.name, "no joint PD on the search grid meets the robustness rule")


def design_pd(arm: Arm, *, kp=None, kd=None, theta_ref=(0.0, 0.0), theta=None, transition="auto",
              rate: float = DEFAULT_RATE) -> Design:
    """Collocated joint PD: ``tau_i = kp_i (theta_r,i - theta_i) - kd_i theta_i_dot``.

    Parameters
    ----------
    arm : Arm
        The arm.
    kp : float or (float, float), optional
        Proportional gains, N m/rad (default: :func:`tune_pd`, with ``kd``).
    kd : float or (float, float), optional
        Rate gains, N m s/rad. The elbow loop sees a very small effective inertia, and a large
        ``kd[1]`` makes the sampled loop unstable (check :attr:`Design.stable`).
    theta_ref : (float, float)
        Joint set-point, rad.
    theta : (float, float), optional
        Configuration of the closed-loop linear model, rad (default ``theta_ref``).
    transition : "auto", SetpointTransition or None
        Set-point transition, as in :func:`~flexcontrol.design.lqr.design_lqr`.
    rate : float
        Controller rate, Hz.

    Returns
    -------
    Design

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> d = design_pd(Arm.from_preset(), kp=(2.0, 1.0), kd=(0.3, 0.05), theta_ref=(0.2, 0.0))
    >>> float(d.gain[0, 0]), float(d.gain[0, 6]), d.stable
    (2.0, 0.3, True)
    """
    from flexcontrol.design.setpoint import resolve_transition

    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    info: dict[str, Any] = {"rule": "given"}
    if kp is None and kd is None:
        kp, kd, tuned = tune_pd(arm, th, rate=rate)
        info = {"rule": "tuned", **tuned}
    elif kp is None or kd is None:
        raise InputError("kp" if kp is None else "kd", None, "must be given together with the other gain (or neither)")
    kp = _gain_pair("kp", kp)
    kd = _gain_pair("kd", kd)
    if np.any(kp <= 0):
        raise InputError("kp", kp.tolist(), "must be > 0 N m/rad (a rigid mode stays unstable otherwise)")
    K = _pd_gain(arm.nq, kp, kd)
    tr = resolve_transition(arm, th, transition, gain=K, rate=rate)
    info.update(kp=kp.tolist(), kd=kd.tolist(), transition_s=None if tr is None else tr.total_time)
    return _static_design("pd", arm, th, th_ref, rate, K, discrete=False, info=info, transition=tr)
