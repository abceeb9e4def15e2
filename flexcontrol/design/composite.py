"""Two-time-scale composite control (singular perturbation) of Siciliano & Book.

B. Siciliano and W. J. Book, "A singular perturbation approach to control of lightweight flexible
manipulators", Int. J. Robotics Research 7(4), 1988. With ``H = B(q)^-1`` partitioned by joints
(``t``) and deflections (``d``), the deflections are fast variables when the links are stiff
relative to the commanded motion. The control is ``u = u_s + u_f``:

* slow: on the slow manifold the arm moves as its rigid model, whose inertia is the joint block
  ``B_tt(theta)`` (the inverse of the Schur complement of ``H``); ``u_s = B_tt(theta) (-Kp (theta -
  theta_r) - Kv theta_dot)`` is a computed-torque PD, with ``Kp = w_s^2``, ``Kv = 2 zeta_s w_s``
  and the slow bandwidth ``w_s`` a third of the first pinned flexible frequency (time-scale
  separation), capped per joint so that its rate gain ``B_ii Kv_i`` stays within the bounded gain
  of :func:`~flexcontrol.linear.modal.modal_controllability` (sampled-loop limit);
* fast: the quasi-static deflection under ``u_s`` is ``delta_bar = K_d^-1 H_dd^-1 H_dt u_s``;
  the boundary-layer system in ``delta - delta_bar`` is ``ddot = -H_dd K_d (delta - delta_bar) +
  H_dt u_f``, stabilised by an LQR ``u_f = -Kf1 (delta - delta_bar) - Kf2 delta_dot`` (frozen at
  the design configuration; weights: deformation and kinetic energy, torques as in
  :func:`~flexcontrol.design.lqr.default_weights`).

Velocity-product terms are neglected (they are second order at the speeds the slow bandwidth
allows). The design's linearisation at the set-point is a static state feedback, whose sampled
loop gives the margins.

On the benchmark arm the elbow sees a very small inertia at high frequency, so the cap holds
the elbow's slow bandwidth to about 0.25 rad/s at 1 kHz: the composite design is robust but slow
there (decay rate about 0.2 1/s), and its fast part adds little damping to the left-alone modes.

Examples
--------
>>> from flexcontrol import Arm
>>> d = design_composite(Arm.from_preset(), theta_ref=(0.5, 0.5))
>>> d.name, d.stable
('composite', True)
"""

from __future__ import annotations

import math

import numpy as np

from flexcontrol.design.base import DEFAULT_RATE, Design, _setup, _static_design
from flexcontrol.design.setpoint import MovingReference, resolve_transition
from flexcontrol.errors import InputError
from flexcontrol.linear.modal import modal_controllability

__all__ = ["CompositeController", "design_composite"]


def _blocks(arm, q):
    """(B_tt, M) at q: the rigid inertia and the map from the slow torque to delta_bar."""
    B = arm.mass_matrix(q)
    H = np.linalg.inv(B)
    Kd = np.diag(arm.stiffness_matrix)[2:]
    M = np.linalg.solve(H[2:, 2:] * Kd[None, :], H[2:, :2])    # (H_dd K_d)^-1 H_dt
    return B[:2, :2], M


class CompositeController:
    """``u = B_tt(theta) (-Kp e - Kv theta_dot) + u_f``, ``u_f = -Kf1 (delta - delta_bar) - Kf2 delta_dot``.

    ``e = theta - theta_r(t)``, with the set-point moving along ``transition`` from the first
    reading after :meth:`reset`. ``B_tt`` and ``delta_bar`` are evaluated at the measured
    configuration every sample.
    """

    def __init__(self, arm, x_ref, *, kp, kv, kf1, kf2, transition=None):
        self.arm = arm
        self.kp, self.kv = np.asarray(kp, dtype=float), np.asarray(kv, dtype=float)
        self.kf1, self.kf2 = np.asarray(kf1, dtype=float), np.asarray(kf2, dtype=float)
        self.x_ref = np.asarray(x_ref, dtype=float)
        self.reference = MovingReference(self.x_ref, transition)

    def reset(self) -> None:
        """Forget the transition's start."""
        self.reference.reset()

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        x = np.asarray(y, dtype=float)
        nq = self.arm.nq
        if not self.reference.started:
            self.reference.start(t, x[:2])
        r = self.reference(t)
        q = x[:nq]
        Btt, M = _blocks(self.arm, q)
        us = Btt @ (-self.kp * (x[:2] - r[:2]) - self.kv * x[nq:nq + 2])
        uf = -self.kf1 @ (x[2:nq] - M @ us) - self.kf2 @ x[nq + 2:]
        return us + uf


def _fast_gains(arm, q, R):
    import control as ct

    B = arm.mass_matrix(q)
    H = np.linalg.inv(B)
    Kd = np.diag(np.diag(arm.stiffness_matrix)[2:])
    nd = Kd.shape[0]
    A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-H[2:, 2:] @ Kd, np.zeros((nd, nd))]])
    Bf = np.vstack([np.zeros((nd, 2)), H[2:, :2]])
    Q = np.block([[Kd, np.zeros((nd, nd))], [np.zeros((nd, nd)), B[2:, 2:]]])   # deformation + kinetic energy
    K, _, _ = ct.lqr(A, Bf, Q, R)
    K = np.asarray(K)
    return K[:, :nd], K[:, nd:]


def design_composite(arm, *, theta_ref=(0.0, 0.0), theta=None, slow_damping: float = 0.9,
                     slow_fraction: float = 1.0 / 3.0, fast_weight: float = 0.01, transition="auto",
                     rate: float = DEFAULT_RATE) -> Design:
    """Composite slow/fast controller (see the module docstring).

    Parameters
    ----------
    arm : Arm
        The design model.
    theta_ref : (float, float)
        Joint set-point, rad.
    theta : (float, float), optional
        Configuration of the fast gains and of the linearisation, rad (default ``theta_ref``).
    slow_damping : float
        Damping ratio of the slow (rigid) loop.
    slow_fraction : float
        Slow bandwidth as a fraction of the first pinned flexible frequency.
    fast_weight : float
        Scale of the fast LQR's state weights against its torque weights.
    transition : "auto", SetpointTransition or None
        Set-point transition.
    rate : float
        Controller rate, Hz.

    Returns
    -------
    Design
        ``controller`` is a :class:`CompositeController`; ``gain`` its linearisation at the
        set-point (the loop the margins are computed on).
    """
    from flexcontrol.design.lqr import default_weights

    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    for name, v in (("slow_damping", slow_damping), ("slow_fraction", slow_fraction), ("fast_weight", fast_weight)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise InputError(name, v, "must be a finite number > 0")
    nq = arm.nq
    q = np.zeros(nq)
    q[:2] = th
    mc = modal_controllability(arm, th, rate=rate)
    Btt0 = arm.mass_matrix(q)[:2, :2]
    # per joint: slow bandwidth, capped so the joint's rate gain stays within the bounded gain of
    # the controllability measure (the sampled loop of a joint that sees a small inertia)
    ws = np.minimum(2 * math.pi * float(mc.frequencies_hz[0]) * slow_fraction,
                    mc.reference_gain / (2 * slow_damping * np.diag(Btt0)))
    kp, kv = ws * ws, 2 * slow_damping * ws
    kf1, kf2 = _fast_gains(arm, q, default_weights(arm, th)[1] / fast_weight)
    Btt, M = _blocks(arm, q)
    Ks = np.zeros((2, 2 * nq))
    Ks[:, :2] = Btt * kp[None, :]
    Ks[:, nq:nq + 2] = Btt * kv[None, :]
    K = (np.eye(2) + kf1 @ M) @ Ks
    K[:, 2:nq] += kf1
    K[:, nq + 2:] += kf2
    tr = resolve_transition(arm, th, transition, gain=K, rate=rate)
    d = _static_design("composite", arm, th, th_ref, rate, K, discrete=False, transition=None,
                       info={"slow_bandwidth_rad_s": ws.tolist(), "slow_damping": slow_damping, "kp": kp.tolist(),
                             "kv": kv.tolist(), "transition_s": None if tr is None else tr.total_time})
    ctrl = CompositeController(arm, d.x_ref, kp=kp, kv=kv, kf1=kf1, kf2=kf2, transition=tr)
    return Design(name=d.name, controller=ctrl, gain=d.gain, closed_loop=d.closed_loop, poles=d.poles,
                  sampled_poles=d.sampled_poles, theta=d.theta, x_ref=d.x_ref, rate=d.rate, info=d.info, arm=arm,
                  loop=d.loop)
