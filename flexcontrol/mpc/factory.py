"""One entry point for the MPC controllers: :func:`build` (used by the command line and studies).

Under gravity (``arm.parameters.gravity``) the reference is the target's deflected equilibrium
and its holding torques (:meth:`~flexcontrol.mpc.problem.MPCProblem.create`); the linear MPC
predicts with the model linearised there (torques as deviations from the holding torques), the
nonlinear ones with the full model (gravity included), and the torque limits bound the total
torque.
"""

from __future__ import annotations

from flexcontrol.errors import InputError

__all__ = ["KINDS", "BOUND_MARGIN", "build"]

#: Controller kinds of :func:`build`.
KINDS = ("lmpc", "nmpc", "nmpc-rti")
#: Default deflection bound over the deflection a set-point transition is calibrated for: the
#: bound is a safety net that stays inactive on the designed move. An active soft bound on the
#: first mode makes a short horizon fight it with the modes it cannot see (preset arm on the
#: exact plant: N = 10 at 100 Hz, or 200 Hz, or 50 Hz diverge with the bound at the calibrated
#: 15 %, and all run at 20 %).
BOUND_MARGIN = 4.0 / 3.0


def build(kind: str, arm, *, target, horizon: int = 30, rate: float = 100.0, torque_limit=None,
          torque_rate_limit=None, modal_deflection="model", deflection=None, deflection_rate=None,
          output: str = "joints", weights=None, transition="auto", qp_solver: str = "auto"):
    """Build an MPC controller for a rest-to-rest move to ``target`` with good defaults (under
    gravity: see the module docstring).

    Parameters
    ----------
    kind : {"lmpc", "nmpc", "nmpc-rti"}
        Linear MPC (condensed QP), nonlinear MPC solved by IPOPT, or the real-time iteration.
    arm : Arm
        The design model.
    target : (float, float)
        Joint target (theta1, theta2), rad.
    horizon : int
        Prediction horizon, samples.
    rate : float
        Controller rate, Hz.
    torque_limit : (float, float) or None
        |u_i| limits, N m (None: unlimited).
    torque_rate_limit : (float, float) or None
        |du_i/dt| limits, N m/s.
    modal_deflection, deflection, deflection_rate : see :class:`~flexcontrol.mpc.problem.MPCConstraints`
        Soft bounds on the predicted states. By default, with a set-point transition, each
        mode's peak deflection is kept within :data:`BOUND_MARGIN` times the deflection the
        transition is calibrated for (:data:`~flexcontrol.design.setpoint.ALLOWED_DEFLECTION`,
        15 % of the link length), i.e. 20 %: a bound that binds fights the designed move (on the
        preset arm the move to (0.5, 0.5) rad deflects link 1 by 15 % of its length; a 10 %
        bound leaves 0.03 rad of joint error at 3 s, and 15 % destabilises short horizons).
        Without a transition, 5 % (:data:`~flexcontrol.mpc.problem.DEFAULT_DEFLECTION_FRACTION`).
        The explicit model's mass matrix stays definite to about 30 % on the preset arm. A
        bound given here tighter than the calibration stretches an ``"auto"`` transition
        (:func:`~flexcontrol.mpc.defaults.fit_transition`).
    output : {"joints", "tip"}
        Tracked output.
    weights : MPCWeights, optional
        Default: the default discrete LQR's weights at ``rate``
        (:func:`~flexcontrol.mpc.defaults.lqr_defaults`), so that with no active constraint the
        MPC applies the DLQR's torques.
    transition : "auto", SetpointTransition or None
        Motion of the joint reference from the first sample's joint angles to ``target``;
        ``"auto"``: the default LQR's set-point transition (a quintic over about two periods
        of the lowest flexible mode), stretched for moves that would exceed a tighter
        deflection bound (:func:`~flexcontrol.mpc.defaults.fit_transition`); None: a step.
    qp_solver : {"auto", "daqp", "osqp"}
        QP solver of the condensed QP (``"auto"``: DAQP where installed, else OSQP).

    Returns
    -------
    LinearMPC or NonlinearMPC
        Carries ``rate``, ``arm`` and ``torque_limit`` for :func:`flexcontrol.simulate`;
        ``statistics().summary()`` gives step times, fallbacks and a one-line ``message``.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> mpc = build("nmpc-rti", Arm.from_preset(), target=(0.5, 0.5), horizon=10, torque_limit=(1.0, 0.5))
    >>> type(mpc).__name__, mpc.rate, mpc.torque_limit
    ('NonlinearMPC', 100.0, (1.0, 0.5))
    """
    from flexcontrol.mpc.problem import MPCConstraints, MPCProblem

    if kind not in KINDS:
        raise InputError("kind", kind, f"must be one of {', '.join(KINDS)}")
    weights, transition, modal_deflection = _defaults(arm, target, rate, weights, transition, modal_deflection,
                                                      deflection)
    cons = MPCConstraints(torque=torque_limit, torque_rate=torque_rate_limit, modal_deflection=modal_deflection,
                          deflection=deflection, deflection_rate=deflection_rate)
    ocp = MPCProblem.create(arm, target=target, horizon=horizon, rate=rate, output=output, weights=weights,
                            constraints=cons, transition=transition)
    if kind == "lmpc":
        from flexcontrol.mpc.linear import LinearMPC

        return LinearMPC(ocp, qp_solver=qp_solver)
    from flexcontrol.mpc.nonlinear import NonlinearMPC

    if kind == "nmpc":
        return NonlinearMPC(ocp, mode="ipopt")
    return NonlinearMPC(ocp, mode="rti", qp_solver=qp_solver)


def _defaults(arm, target, rate, weights, transition, modal_deflection, deflection):
    """Weights, transition and modal bound of :func:`build` with the LQR-consistent defaults filled in."""
    auto = isinstance(transition, str)
    if weights is None or auto:
        from flexcontrol.mpc.defaults import lqr_defaults

        w, tr = lqr_defaults(arm, target=target, rate=rate, transition=transition)
        weights = w if weights is None else weights
        transition = tr
    if isinstance(modal_deflection, str) and modal_deflection == "model" and transition is not None:
        from flexcontrol.design.setpoint import ALLOWED_DEFLECTION

        modal_deflection = tuple(BOUND_MARGIN * ALLOWED_DEFLECTION * float(L) for L in arm.lengths)
    if auto:
        from flexcontrol.mpc.defaults import fit_transition

        transition = fit_transition(transition, modal_deflection, deflection, margin=BOUND_MARGIN)
    return weights, transition, modal_deflection

