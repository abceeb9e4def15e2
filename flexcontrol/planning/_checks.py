"""Argument checks and small helpers shared by the planners."""

from __future__ import annotations

import math

import numpy as np

from flexcontrol.checks import integer, nonnegative, positive
from flexcontrol.errors import InputError
from flexcontrol.planning.paths import TipPath, rigid_joint_path

__all__ = ["check_path", "check_torque", "plan_times", "rest_state", "held_rest", "gravity_on", "positive", "nonnegative", "integer_at_least"]


def integer_at_least(name: str, val, low: int) -> int:
    """``val`` unless it is not an integer >= ``low``."""
    return integer(name, val, low=low)


#: Memory of a plan per sample relative to a simulation's: the shooting problem keeps states,
#: sensitivities and the solver's factors (an estimate on the safe side).
PLAN_MEMORY_FACTOR = 8


def check_plan_size(arm, duration: float, dt: float) -> None:
    """Refuse, before any allocation, a plan whose samples (``duration / min(dt, 1 ms)``) exceed the
    memory budget of :mod:`flexcontrol.limits` (a one-line InputError naming the duration)."""
    from flexcontrol.limits import check_bytes, simulation_bytes

    n = float(duration) / min(float(dt), 1e-3) + 1.0
    nx = 2 * arm.nq
    if not n < 2 ** 31:
        raise InputError("duration", duration, f"needs {n:.3g} plan samples at {min(dt, 1e-3):g} s, more than 2**31")
    check_bytes(PLAN_MEMORY_FACTOR * simulation_bytes(int(n), nx), what="duration", value=duration,
                detail=f"a plan of {int(n)} samples of {nx} states")


def check_path(arm, path, elbow: str, dt) -> None:
    """Refuse a path that is not a :class:`TipPath`, leaves the workspace or the joint ranges, or
    comes near a singularity (checked on a 1 ms grid), and a bad sample period."""
    if not isinstance(path, TipPath):
        raise InputError("path", type(path).__name__, "must be a TipPath (see flexcontrol.planning.paths)")
    positive("dt", dt)
    check_plan_size(arm, path.duration, dt)
    tt = np.linspace(0.0, path.duration, max(201, int(path.duration / 1e-3) + 1))
    th, _, _ = rigid_joint_path(arm.lengths, path, tt, elbow=elbow)
    lim = arm.parameters.limits
    for j, (lo, hi) in enumerate((lim.theta1, lim.theta2)):
        bad = np.flatnonzero((th[:, j] < lo) | (th[:, j] > hi))
        if len(bad):
            i = int(bad[0])
            raise InputError("path", f"t = {tt[i]:.4g} s",
                             f"needs theta{j + 1} = {th[i, j]:.4g} rad outside the joint range [{lo:g}, {hi:g}]")


def check_torque(limit, t, u, t_pre: float) -> None:
    """Raise an :class:`InputError` naming the first sample where ``|u|`` exceeds ``limit``."""
    if limit is None:
        return
    over = np.abs(u) > np.asarray(limit) * (1 + 1e-9)
    if np.any(over):
        k, j = np.argwhere(over)[0]
        raise InputError("path", f"t = {t[k] - t_pre:.4g} s",
                         f"needs torque {u[k, j]:.4g} N m on joint {j + 1}, above the limit {limit[j]:g} N m")


def plan_times(t_pre: float, move: float, t_post: float, dt: float) -> np.ndarray:
    """Sample times 0, dt, ... covering pre-actuation, move and post-actuation, s."""
    n = int(math.ceil((t_pre + move + t_post) / dt - 1e-9))
    return np.arange(n + 1) * dt


def rest_state(arm, theta) -> np.ndarray:
    """State at rest with joint angles ``theta`` and no deflection."""
    x = np.zeros(2 * arm.nq)
    x[:2] = theta
    return x


def gravity_on(arm) -> bool:
    """True for an arm under gravity (``parameters.gravity`` not zero)."""
    return arm.parameters.gravity != (0.0, 0.0)


def held_rest(arm, tip, theta, *, tol: float = 1e-12, max_iter: int = 20):
    """The deflected equilibrium whose tip is at ``tip`` (m) under gravity, from the rigid joint
    solution ``theta`` (rad): ``(x, u)``, the state and its holding torques (N m).

    Newton's method on the joint angles, the Jacobian the rigid-tip Jacobian with the
    deflections held (the sag changes little with the angles); converges to ``tol`` m.
    """
    from flexcontrol.errors import ModelValidityError

    th = np.array(theta, dtype=float)
    p = np.asarray(tip, dtype=float)
    for _ in range(max_iter):
        x, u = arm.equilibrium(th)
        q = x[:arm.nq]
        err = p - arm.tip_position(q)
        if np.max(np.abs(err)) <= tol:
            return x, u
        J = arm.casadi_function("tip_jacobian")(q)
        th = th + np.linalg.solve(np.asarray(J)[:, :2], err)
    raise ModelValidityError(f"no rest state under gravity puts the tip at {p.round(6).tolist()} m "
                             f"(Newton's method from theta = {np.round(theta, 6).tolist()} rad did not converge)")
