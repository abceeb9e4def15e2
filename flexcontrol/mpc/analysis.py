"""The MPC's law with no constraint active, as a linear design: the same margins and plant checks
as the linear designs.

With no constraint active, the condensed QP of a fixed-linearisation MPC, ``min v' H v + q' v``
with ``q = q0 + Fx dx0``, has the solution ``v = -(2 H)^-1 q``: its first torque is the static
feedback ``u = -K dx0 + (reference terms)``, ``K`` the first two rows of ``(2 H)^-1 Fx``. With the
default weights (the DLQR's, no torque-rate weight, the DLQR's Riccati solution as terminal
cost) ``K`` is the DLQR gain at the MPC's rate. :func:`unconstrained_design` packages it as a
:class:`~flexcontrol.design.base.Design`, so that :func:`~flexcontrol.design.loop_margins` and
the check-plant analysis (:mod:`flexcontrol.design.onplant`) apply to the MPCs as to the linear
designs. The nonlinear MPC gets the law of the linear MPC of its own problem (its real-time
iteration at rest on the target linearises the same model there).

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.mpc.problem import MPCProblem
>>> from flexcontrol.mpc.linear import LinearMPC
>>> d = unconstrained_design(LinearMPC(MPCProblem.create(Arm.from_preset(), target=(0.5, 0.5), horizon=20)))
>>> d.name, d.rate, d.stable
('lmpc-unconstrained', 100.0, True)
"""

from __future__ import annotations

import numpy as np

__all__ = ["unconstrained_gain", "unconstrained_design"]


def unconstrained_gain(mpc) -> np.ndarray | None:
    """``K`` (2, nx) of the MPC's first torque with no constraint active, ``u = -K (x - x_lin) + ...``
    (N m per rad, m, rad/s, m/s); None when the law has memory (a torque-rate weight) or the
    MPC tracks the tip (a configuration-dependent output)."""
    from flexcontrol.mpc.linear import LinearMPC

    p = mpc.problem
    if np.any(np.asarray(p.weights.torque_rate) != 0) or p.output != "joints":
        return None
    lin = mpc if isinstance(mpc, LinearMPC) and getattr(mpc, "formulation", None) == "condensed" else LinearMPC(p)
    qp = lin._qp
    return np.linalg.solve(2.0 * qp.H, qp.Fx)[:qp.nu]


def unconstrained_design(mpc):
    """The :class:`~flexcontrol.design.base.Design` of the MPC's unconstrained law at its rate
    (see the module docstring); None where :func:`unconstrained_gain` is None."""
    from flexcontrol.design.base import _static_design

    K = unconstrained_gain(mpc)
    if K is None:
        return None
    p = mpc.problem
    th = p.x_ref[-1, :2]
    kind = "nmpc" if type(mpc).__name__ == "NonlinearMPC" else "lmpc"
    return _static_design(f"{kind}-unconstrained", p.arm, th, th, p.rate, K, discrete=True,
                          info={"horizon": p.horizon, "source": "first torque of the unconstrained condensed QP"})
