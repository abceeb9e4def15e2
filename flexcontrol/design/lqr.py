"""Linear-quadratic regulators, continuous or discrete at the controller rate, with optional
integral action.

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm
>>> from flexcontrol.design.lqr import design_lqr
>>> d = design_lqr(Arm.from_preset(), theta_ref=(0.5, 0.5), discrete=True)
>>> d.gain.shape, d.stable
((2, 12), True)
>>> K, S, E = d.lqr
>>> bool(np.all(np.abs(E) < 1))
True
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from flexcontrol.design.base import (DEFAULT_RATE, Design, LoopModel, _check_controllable, _closed_loop, _setup,
                                     _static_design, _u_ff, _weight, _x_ref)
from flexcontrol.design.setpoint import MovingReference, resolve_transition
from flexcontrol.errors import InputError
from flexcontrol.linear.system import check_arm, check_configuration, linearize_matrices
from flexcontrol.model.arm import Arm

__all__ = ["TIP_SCALE", "KINETIC_WEIGHTS", "MIN_DAMPING", "default_weights", "IntegralStateFeedback", "design_lqr"]

#: Tip error scale of the default weights, as a fraction of the reach ``l1 + l2``.
TIP_SCALE = 0.03
#: Weights of the kinetic energy ``qd^T B(theta) qd`` tried by the default design, 1/J: the first
#: that leaves every controllable mode damped to at least MIN_DAMPING is kept.
KINETIC_WEIGHTS = (10.0, 30.0, 90.0)
KINETIC_WEIGHT = KINETIC_WEIGHTS[0]
#: Smallest damping ratio the default LQR leaves on a mode the joints can control.
MIN_DAMPING = 0.05


def default_weights(arm: Arm, theta=(0.0, 0.0), *, kinetic_weight: float = KINETIC_WEIGHT
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The default LQR weights ``(Q, R)`` at a configuration, by rule (any arm).

    * tip: ``|tip error|^2 / (TIP_SCALE * reach)^2`` with the linearised tip map (deflections
      included), so vibration is penalised where it matters, at the tip;
    * joints: ``|theta - theta_ref|^2`` (1/rad^2), so the joint solution is the one kept;
    * rates: ``kinetic_weight * qd^T B(theta) qd``, twice the kinetic energy (1/J): damping is
      asked of every mode in proportion to its energy, whatever the coordinates' scaling
      (:func:`design_lqr` raises the weight through :data:`KINETIC_WEIGHTS` until every
      controllable mode has a damping ratio of at least :data:`MIN_DAMPING`);
    * torques: ``R_i = sqrt(J_max / J_i)`` (1/(N m)^2), with ``J_i`` the smallest inertia joint i
      sees over the modelled modes (:func:`~flexcontrol.linear.modal.joint_effective_inertia`):
      a joint that drives a stiff light local mode gets smaller gains, so its sampled loop keeps
      its margins and one sample of delay.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> Q, R = default_weights(Arm.from_preset(), (0.5, 0.5))
    >>> Q.shape, R.round(1).tolist()
    ((12, 12), [[1.0, 0.0], [0.0, 24.0]])
    """
    from flexcontrol.linear.modal import joint_effective_inertia

    th = check_configuration(arm, theta)
    nq = arm.nq
    Ct = linearize_matrices(arm, th, outputs=("tip",)).C[:, :nq]
    q = np.zeros(nq)
    q[:2] = th
    Q = np.zeros((2 * nq, 2 * nq))
    Q[:nq, :nq] = Ct.T @ Ct / (TIP_SCALE * sum(arm.lengths)) ** 2
    Q[0, 0] += 1.0
    Q[1, 1] += 1.0
    Q[nq:, nq:] = kinetic_weight * arm.mass_matrix(q)
    J = joint_effective_inertia(arm, th)
    return 0.5 * (Q + Q.T), np.diag(np.sqrt(np.max(J) / J))


class IntegralStateFeedback:
    """``u = u_ff - Kx (x - r) - Ki z`` with ``z[k+1] = z[k] + T e[k]`` (integral action).

    ``e = error(x, r)`` is the joint-angle error ``theta - theta_r`` (rad) or the tip-position
    error ``tip(q) - tip(q_r)`` (m, exact kinematics), ``r`` the reference state (``x_ref``, or
    moving along ``transition`` from the first reading). Call :meth:`reset` before a run (the
    simulator does).

    Parameters
    ----------
    gain_x : array_like, shape (2, nx)
    gain_i : array_like, shape (2, 2)
        Integrator gains, N m per (rad s) or per (m s).
    x_ref : array_like, shape (nx,)
    period : float
        Sample period T, s (the rate the controller is called at).
    error : callable
        ``e = error(x, r)``, shape (2,).
    transition : SetpointTransition, optional
        Set-point profile (default: a step).
    u_ff : array_like, shape (2,), optional
        Constant feedforward torque, N m (the holding torques at the target under gravity, so
        that the integrators start from zero and only take up the model's error).
    """

    def __init__(self, gain_x, gain_i, x_ref, *, period: float, error, transition=None, u_ff=None):
        self.gain_x = np.array(gain_x, dtype=float)
        self.gain_i = np.array(gain_i, dtype=float)
        self.x_ref = np.array(x_ref, dtype=float)
        self.period = float(period)
        self._error = error
        self.reference = MovingReference(self.x_ref, transition)
        self._z = np.zeros(self.gain_i.shape[1])
        self.u_ff = None if u_ff is None else np.array(u_ff, dtype=float).reshape(2)

    def reset(self) -> None:
        """Clear the integrator and the transition."""
        self._z = np.zeros(self.gain_i.shape[1])
        self.reference.reset()

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        x = np.asarray(y, dtype=float)
        if not self.reference.started:
            self.reference.start(t, x[:2])
        r = self.reference(t)
        u = -self.gain_x @ (x - r) - self.gain_i @ self._z
        if self.u_ff is not None:
            u = u + self.u_ff
        self._z = self._z + self.period * self._error(x, r)
        return u


def _state_weights(arm, Q, theta):
    nq = arm.nq
    if Q is None:
        return default_weights(arm, theta)[0]
    a = np.asarray(Q, dtype=float) if not isinstance(Q, str) else None
    if a is not None and a.shape == (4,):
        qt, qd, qv, qw = a
        return _weight("Q", np.diag([qt, qt] + [qd] * (nq - 2) + [qv, qv] + [qw] * (nq - 2)), 2 * nq,
                       definite=False)
    return _weight("Q", Q, 2 * nq, definite=False)


_ACTUATORS = ("tau1", "tau2")


def _tip_target_to_theta(arm, tip_ref, elbow_hint):
    """Rigid (undeflected) inverse kinematics: joint angles putting the tip at tip_ref (m)."""
    try:
        p = np.asarray(tip_ref, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError("tip_ref", tip_ref, "must be a tip position (x, y) in m") from None
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise InputError("tip_ref", tip_ref, "must be a finite tip position (x, y) in m")
    l1, l2 = arm.lengths
    c2 = (p @ p - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if not -1.0 <= c2 <= 1.0:
        raise InputError("tip_ref", p.tolist(), f"is out of reach (|p| must lie in [{abs(l1 - l2):g}, {l1 + l2:g}] m)")
    th2 = math.acos(c2) * (1.0 if elbow_hint >= 0 else -1.0)
    th1 = math.atan2(p[1], p[0]) - math.atan2(l2 * math.sin(th2), l1 + l2 * math.cos(th2))
    return check_configuration(arm, (th1, th2), field_name="tip_ref (joint solution)")


def design_lqr(arm: Arm, *, theta_ref=(0.0, 0.0), tip_ref=None, theta=None, Q=None, R=None,
               discrete: bool = False, integral: str | None = None, Qi=(100.0, 100.0),
               actuators: Sequence[str] = _ACTUATORS, transition="auto",
               rate: float = DEFAULT_RATE) -> Design:
    """Linear-quadratic regulator, continuous or discrete (``control.dlqr`` on the ZOH model at
    ``rate``, weights scaled by the period), minimising ``int dx^T Q dx + du^T R du dt``.

    Parameters
    ----------
    arm : Arm
        The arm.
    theta_ref, tip_ref : (float, float)
        Joint set-point (rad), or a tip set-point (x, y) in m (undeflected joint solution on the
        elbow side of ``theta_ref[1]``).
    theta : (float, float), optional
        Design configuration, rad (default: the set-point).
    Q, R : array_like, optional
        State weights (a 2 nq matrix, 2 nq diagonal entries, or 4 group values: angles 1/rad^2,
        deflections 1/m^2, joint rates, deflection rates; symmetric PSD) and torque weights
        (1/(N m)^2, PD). Default :func:`default_weights` (kinetic weight by rule).
    discrete : bool
        Design on the sampled model.
    integral, Qi : {None, "joints", "tip"}, array_like
        Integral action on the joint or tip error, and its weights (1/(rad^2 s^2), 1/(m^2 s^2)).
    actuators : sequence of str
        Torques the regulator may use (``"tau1"``, ``"tau2"``); an unused torque is held at 0.
    transition : "auto", SetpointTransition or None
        Set-point motion from the first reading (:mod:`flexcontrol.design.setpoint`); None a
        step (then a compiled :class:`~flexcontrol.sim.feedback.LinearStateFeedback`).
    rate : float
        Controller rate, Hz.

    Returns
    -------
    Design
        ``lqr`` holds ``(K, S, E)`` as returned by python-control.

    Raises
    ------
    InputError
        Non-symmetric or indefinite weights, an uncontrollable request (one actuator only) or
        a set-point outside the joint ranges.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> d = design_lqr(Arm.from_preset(), theta_ref=(0.5, 0.5))
    >>> d.name, d.stable, d.closed_loop.isctime()
    ('lqr', True, True)
    """
    check_arm(arm)
    if tip_ref is not None:
        hint = check_configuration(arm, theta_ref, field_name="theta_ref")[1]
        theta_ref = _tip_target_to_theta(arm, tip_ref, hint if hint != 0 else 1.0)
    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    acts, cols = _actuator_columns(actuators)
    if integral not in (None, "joints", "tip"):
        raise InputError("integral", integral, "must be None, 'joints' or 'tip'")
    lmc = linearize_matrices(arm, th)
    _check_controllable(lmc.A, lmc.B[:, cols], "actuators", list(acts))
    if Q is None and integral is None:
        Q = _damping_weights(arm, th, cols, R, rate, discrete)
    Qm = _state_weights(arm, Q, th)
    Rm = _weight("R", default_weights(arm, th)[1] if R is None else R, 2, definite=True)[np.ix_(cols, cols)]
    Qim = None if integral is None else _weight("Qi", Qi, 2, definite=False)
    lm = linearize_matrices(arm, th, dt=1.0 / rate if discrete else None, outputs=("joints", "tip"))
    Kc, S, E = _solve_riccati(lm, cols, Qm, Rm, integral, Qim, 1.0 / rate, discrete)
    Kfull = np.zeros((2, Kc.shape[1]))
    Kfull[cols] = Kc
    name, tr = ("dlqr" if discrete else "lqr"), resolve_transition(arm, th, transition, gain=Kfull, rate=rate)
    info = {"Q": np.diag(Qm).tolist(), "R": np.diag(Rm).tolist(), "discrete": discrete, "integral": integral,
            "actuators": list(acts), "transition_s": None if tr is None else tr.total_time,
            "tip_ref": None if tip_ref is None else [float(v) for v in np.ravel(tip_ref)],
            **_modal_report(arm, th, Kfull, rate)}
    if integral is None:
        return _static_design(name, arm, th, th_ref, rate, Kfull, discrete=discrete, info=info, lqr=(Kc, S, E),
                              transition=tr)
    return _integral_design(name, arm, th, th_ref, rate, Kfull, integral=integral, discrete=discrete,
                            info=info, lqr=(Kc, S, E), transition=tr)


def _modal_report(arm, th, K, rate):
    """Left-alone modes (Hz) and the smallest damping of the controlled ones in the sampled loop."""
    from flexcontrol.design.pd import modal_rates
    from flexcontrol.linear.modal import modal_controllability

    mc = modal_controllability(arm, th, rate=rate)
    left = mc.frequencies_hz[~mc.controllable]
    lmd = linearize_matrices(arm, th, dt=1.0 / rate)
    zs = np.linalg.eigvals(lmd.A - lmd.B @ K[:, :2 * arm.nq])
    return {"left_alone_hz": left.tolist(), "min_damping": modal_rates(zs, rate, left)[1]}


def _actuator_columns(actuators):
    acts = tuple(actuators) if not isinstance(actuators, str) else (actuators,)
    if not acts or any(a not in _ACTUATORS for a in acts) or len(set(acts)) != len(acts):
        raise InputError("actuators", actuators, "must be a non-empty subset of ('tau1', 'tau2')")
    return acts, [_ACTUATORS.index(a) for a in acts]


def _damping_weights(arm, th, cols, R, rate, discrete):
    """Default Q with the smallest kinetic weight of :data:`KINETIC_WEIGHTS` that damps every
    controllable mode to :data:`MIN_DAMPING` (the largest if none does)."""
    from flexcontrol.design.pd import modal_rates
    from flexcontrol.linear.modal import modal_controllability

    mc = modal_controllability(arm, th, rate=rate)
    left = mc.frequencies_hz[~mc.controllable]
    lm = linearize_matrices(arm, th, dt=1.0 / rate if discrete else None, outputs=("joints", "tip"))
    lmd = linearize_matrices(arm, th, dt=1.0 / rate)
    for kw in KINETIC_WEIGHTS:
        Q, R0 = default_weights(arm, th, kinetic_weight=kw)
        Rm = _weight("R", R0 if R is None else R, 2, definite=True)[np.ix_(cols, cols)]
        K = np.zeros((2, 2 * arm.nq))
        K[cols] = _solve_riccati(lm, cols, Q, Rm, None, None, 1.0 / rate, discrete)[0]
        if modal_rates(np.linalg.eigvals(lmd.A - lmd.B @ K), rate, left)[1] >= MIN_DAMPING:
            break
    return Q


def _integrator_blocks(A, Ci, dt, discrete):
    """State matrix of the plant augmented with the integrators of the error ``Ci x``."""
    nx = A.shape[0]
    if discrete:
        return np.block([[A, np.zeros((nx, 2))], [dt * Ci, np.eye(2)]])
    return np.block([[A, np.zeros((nx, 2))], [Ci, np.zeros((2, 2))]])


def _solve_riccati(lm, cols, Qm, Rm, integral, Qim, dt, discrete):
    """``(K, S, E)`` of python-control's ``lqr`` / ``dlqr`` (weights scaled by the period when discrete)."""
    import control as ct

    nx = lm.A.shape[0]
    A, B = lm.A, lm.B[:, cols]
    if integral is not None:
        Ci = lm.C[:2] if integral == "joints" else lm.C[2:4]
        A = _integrator_blocks(A, Ci, dt, discrete)
        B = np.vstack([B, np.zeros((2, B.shape[1]))])
        Qm = np.block([[Qm, np.zeros((nx, 2))], [np.zeros((2, nx)), Qim]])
    try:
        if discrete:
            K, S, E = ct.dlqr(A, B, Qm * dt, Rm * dt)
        else:
            K, S, E = ct.lqr(A, B, Qm, Rm)
    except (ValueError, np.linalg.LinAlgError, ct.ControlArgument) as err:
        raise InputError("Q", "weights", f"give no stabilising Riccati solution ({str(err).splitlines()[0]})") from None
    return np.asarray(K), np.asarray(S), np.asarray(E)


def _integral_design(name, arm, th, th_ref, rate, Kfull, *, integral, discrete, info, lqr, transition):
    """Package ``u = u_ff - Kx (x - x_ref) - Ki z`` with integrators ``z`` of the joint or tip error
    (``u_ff`` the holding torques at the target under gravity, ``x_ref`` its deflected equilibrium)."""
    nq, nx = arm.nq, 2 * arm.nq
    dt = 1.0 / rate
    lmd = linearize_matrices(arm, th, dt=dt, outputs=("joints", "tip"))
    lmall = linearize_matrices(arm, th, dt=dt if discrete else None)
    lmo = linearize_matrices(arm, th, dt=dt if discrete else None, outputs=("joints", "tip"))
    x_ref = _x_ref(arm, th_ref)
    Kx, Ki = Kfull[:, :nx], Kfull[:, nx:]
    Nx = np.eye(nx, 2)
    Ci = lmo.C[:2] if integral == "joints" else lmo.C[2:4]
    Aa = _integrator_blocks(lmall.A, Ci, dt, discrete)
    Ba = np.vstack([lmall.B, np.zeros((2, 2))])
    Er = np.vstack([np.zeros((nx, 2)), -(dt if discrete else 1.0) * Ci @ Nx])
    Acl = Aa - Ba @ Kfull
    Kr = np.vstack([Ba @ Kx @ Nx + Er, Kx @ Nx])
    cl = _closed_loop(lmall, Acl, Kr, Kfull, dt=lmall.dt, extra_states=("z1", "z2"))
    Cid = lmd.C[:2] if integral == "joints" else lmd.C[2:4]
    Aad = _integrator_blocks(lmd.A, Cid, dt, True)
    Bad = np.vstack([lmd.B, np.zeros((2, 2))])
    if integral == "joints":
        def err(x, r):
            return x[:2] - r[:2]
    else:
        def err(x, r):
            return arm.tip_position(x[:nq]) - arm.tip_position(r[:nq])
    ctrl = IntegralStateFeedback(Kx, Ki, x_ref, period=dt, error=err, transition=transition, u_ff=_u_ff(arm, th_ref))
    return Design(name=f"{name}+int-{integral}", controller=ctrl, gain=Kfull, closed_loop=cl,
                  poles=np.linalg.eigvals(Acl), sampled_poles=np.linalg.eigvals(Aad - Bad @ Kfull), theta=th,
                  x_ref=x_ref, rate=rate, lqr=lqr, info=info, arm=arm,
                  loop=LoopModel(A=Aad, B=Bad, C=Kfull, dt=dt))
