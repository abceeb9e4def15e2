"""One entry point for the MPC controllers: :func:`build` (used by the command line and studies)."""

from __future__ import annotations

from flexcontrol.errors import InputError

__all__ = ["KINDS", "build"]

#: Controller kinds of :func:`build`.
KINDS = ("lmpc", "nmpc", "nmpc-rti")


def build(kind: str, arm, *, target, horizon: int = 30, rate: float = 100.0, torque_limit=None,
          torque_rate_limit=None, modal_deflection="model", deflection=None, deflection_rate=None,
          output: str = "joints", weights=None, qp_solver: str = "auto"):
    """Build an MPC controller for a rest-to-rest move to ``target`` with good defaults.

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
        Soft bounds on the predicted states; by default each mode's peak deflection is kept
        within 5 % of the link length (the design model's validity region).
    output : {"joints", "tip"}
        Tracked output.
    weights : MPCWeights, optional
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
    cons = MPCConstraints(torque=torque_limit, torque_rate=torque_rate_limit, modal_deflection=modal_deflection,
                          deflection=deflection, deflection_rate=deflection_rate)
    ocp = MPCProblem.create(arm, target=target, horizon=horizon, rate=rate, output=output, weights=weights,
                            constraints=cons)
    if kind == "lmpc":
        from flexcontrol.mpc.linear import LinearMPC

        return LinearMPC(ocp, qp_solver=qp_solver)
    from flexcontrol.mpc.nonlinear import NonlinearMPC

    if kind == "nmpc":
        return NonlinearMPC(ocp, mode="ipopt")
    return NonlinearMPC(ocp, mode="rti", qp_solver=qp_solver)
