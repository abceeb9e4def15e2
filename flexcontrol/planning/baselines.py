"""Rigid-arm baselines on equal terms with the inversion (same plan object, same feedback).

:func:`computed_torque_plan`: rigid-arm inverse dynamics with deflections frozen at zero along
the rigid inverse-kinematics path. :func:`joint_pd_plan`: the same joint path with no
feedforward, tracked by feedback alone.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.planning.paths import line
>>> ct = computed_torque_plan(Arm.from_preset(), line((0.5, 0.5), (0.1, 0.6), 1.5))
>>> ct.method, ct.t_pre, bool(ct.peak_torque[0] > 0)
('rigid-computed-torque', 0.0, True)
"""

from __future__ import annotations

import time

import numpy as np

from flexcontrol.planning._checks import check_path, check_torque, plan_times
from flexcontrol.planning.paths import TipPath, rigid_joint_path
from flexcontrol.planning.plan import FeedforwardPlan

__all__ = ["computed_torque_plan", "joint_pd_plan", "rigid_inverse_dynamics"]


def rigid_inverse_dynamics(arm, th, thd, thdd):
    """Joint torques (n, 2), N m, of the arm with its deflections frozen at zero along the joint
    path ``th`` (rad), ``thd``, ``thdd``: inertia, bias forces and, under gravity or with joint
    friction, the loads of :mod:`flexcontrol.model.loads`."""
    n = len(th)
    q = np.zeros((n, arm.nq))
    qd = np.zeros((n, arm.nq))
    q[:, :2], qd[:, :2] = th, thd
    B = arm.mass_matrix(q)[:, :2, :2]
    h = arm.bias_forces(q, qd)[:, :2]
    u = np.einsum("nij,nj->ni", B, thdd) + h
    if not arm.ideal_loads:
        u = u - np.asarray(arm._loads.map(n)(q.T, qd.T)).T[:, :2]
    return u


def computed_torque_plan(arm, path: TipPath, *, dt: float = 1e-3, elbow: str = "positive",
                         t_post: float = 0.0) -> FeedforwardPlan:
    """Rigid-arm computed torque: inverse dynamics along the rigid IK path, deflections at zero."""
    started = time.perf_counter()
    check_path(arm, path, elbow, dt)
    t = plan_times(0.0, path.duration, t_post, dt)
    th, thd, thdd = rigid_joint_path(arm.lengths, path, t, elbow=elbow)
    u = rigid_inverse_dynamics(arm, th, thd, thdd)
    check_torque(arm.parameters.limits.torque, t, u, 0.0)
    x = np.zeros((len(t), 2 * arm.nq))
    x[:, :2], x[:, arm.nq:arm.nq + 2] = th, thd
    info = {"dt": dt, "elbow": elbow}
    if arm.parameters.gravity != (0.0, 0.0):    # the rigid arm's weight is held after the move
        info["holding_torque_end"] = [float(v) for v in u[-1]]
    return FeedforwardPlan(t=t, u_ff=u, x_ref=x, tip_ref=path.position(t), t_pre=0.0, t_post=t_post,
                           move_duration=path.duration, method="rigid-computed-torque",
                           message="rigid-arm inverse dynamics along the rigid inverse-kinematics path",
                           solve_time=time.perf_counter() - started, info=info)


def joint_pd_plan(arm, path: TipPath, *, dt: float = 1e-3, elbow: str = "positive", t_post: float = 0.0) -> FeedforwardPlan:
    """The rigid inverse-kinematics joint path with no feedforward (tracked by feedback alone)."""
    plan = computed_torque_plan(arm, path, dt=dt, elbow=elbow, t_post=t_post)
    return FeedforwardPlan(t=plan.t, u_ff=np.zeros_like(plan.u_ff), x_ref=plan.x_ref, tip_ref=plan.tip_ref,
                           t_pre=0.0, t_post=t_post, move_duration=plan.move_duration, method="joint-pd",
                           message="joint-space tracking of the rigid inverse-kinematics path",
                           solve_time=plan.solve_time, info=plan.info)
