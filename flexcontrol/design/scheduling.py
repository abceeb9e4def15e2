"""Gain scheduling: LQR designs on a grid of elbow angles, gains interpolated in the elbow angle.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.design.scheduling import design_scheduled
>>> design_scheduled(Arm.from_preset(), [0.0, 0.5], theta_ref=(0.5, 0.5)).stable
True
"""

from __future__ import annotations

import numpy as np

from flexcontrol.design.base import DEFAULT_RATE, ScheduledDesign, _x_ref
from flexcontrol.design.lqr import design_lqr
from flexcontrol.design.setpoint import MovingReference, resolve_transition
from flexcontrol.errors import InputError
from flexcontrol.linear.system import check_arm, check_configuration
from flexcontrol.model.arm import Arm

__all__ = ["ScheduledFeedback", "design_scheduled"]


def _interpolate(grid, values, theta2: float) -> np.ndarray:
    """``values`` (one per grid point) interpolated linearly at ``theta2``; the end values outside."""
    if len(grid) == 1 or theta2 <= grid[0]:
        return values[0]
    if theta2 >= grid[-1]:
        return values[-1]
    k = int(np.searchsorted(grid, theta2) - 1)
    s = (theta2 - grid[k]) / (grid[k + 1] - grid[k])
    return (1.0 - s) * values[k] + s * values[k + 1]


class ScheduledFeedback:
    """``u = u_ff(r2(t)) - K(theta2) (x - r(t))`` with K interpolated linearly in the measured
    elbow angle.

    Outside the grid the end gains are used. ``r(t)`` is ``x_ref``, or moves along
    ``transition`` from the first reading after :meth:`reset`. Under gravity ``u_ff`` (N m) is
    the holding torque table ``holding`` at the elbow angles ``holding_grid`` (rad), interpolated
    linearly in the reference's elbow angle ``r2(t)`` (a feedforward: the measured angle would
    add a gravity stiffness the local designs already account for); without it, zero.
    """

    def __init__(self, theta2_grid, gains, x_ref, transition=None, *, holding_grid=None, holding=None):
        self.grid = np.array(theta2_grid, dtype=float)
        self.gains = np.array(gains, dtype=float)
        self.x_ref = np.array(x_ref, dtype=float)
        self.reference = MovingReference(self.x_ref, transition)
        self.holding_grid = None if holding is None else np.array(holding_grid, dtype=float)
        self.holding = None if holding is None else np.array(holding, dtype=float)

    def gain_at(self, theta2: float) -> np.ndarray:
        """The interpolated gain at elbow angle ``theta2`` (rad)."""
        return _interpolate(self.grid, self.gains, theta2)

    def holding_at(self, theta2: float) -> np.ndarray:
        """The feedforward torque at reference elbow angle ``theta2`` (rad), N m (zero without gravity)."""
        if self.holding is None:
            return np.zeros(2)
        return _interpolate(self.holding_grid, self.holding, theta2)

    def reset(self) -> None:
        """Forget the transition's start."""
        self.reference.reset()

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        x = np.asarray(y, dtype=float)
        if not self.reference.started:
            self.reference.start(t, x[:2])
        r = self.reference(t)
        u = -self.gain_at(float(x[1])) @ (x - r)
        if self.holding is not None:
            u = u + self.holding_at(float(r[1]))
        return u


def design_scheduled(arm: Arm, theta2_grid, *, theta_ref=(0.0, 0.0), Q=None, R=None,
                     discrete: bool = True, transition="auto", rate: float = DEFAULT_RATE) -> ScheduledDesign:
    """Gain-scheduled LQR: designs on a grid of elbow angles, gains interpolated in theta2.

    Without gravity the dynamics do not depend on the shoulder angle, so one grid in theta2
    covers the workspace. Each local design regulates to the same set-point ``theta_ref``.
    Under gravity each local design is linearised about the deflected equilibrium at
    ``(theta_ref[0], theta2_grid[k])`` (the shoulder at the set-point's angle), the reference
    is the set-point's deflected equilibrium and the feedforward the holding torques at the
    grid's configurations and at the set-point, interpolated in the reference's elbow angle
    (:class:`ScheduledFeedback`): exact at rest at the target.

    Parameters
    ----------
    arm : Arm
        The arm.
    theta2_grid : array_like
        Increasing elbow angles, rad, inside the joint range.
    theta_ref : (float, float)
        Joint set-point, rad.
    Q, R, discrete, transition, rate
        As for :func:`design_lqr` (the transition's duration from the modes at the set-point).

    Returns
    -------
    ScheduledDesign

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> s = design_scheduled(Arm.from_preset(), [0.0, 0.5], theta_ref=(0.5, 0.5))
    >>> s.gains.shape, s.stable
    ((2, 2, 12), True)
    """
    check_arm(arm)
    th_ref = check_configuration(arm, theta_ref, field_name="theta_ref")
    try:
        grid = np.atleast_1d(np.asarray(theta2_grid, dtype=float))
    except (TypeError, ValueError):
        raise InputError("theta2_grid", theta2_grid, "must be elbow angles in rad") from None
    if grid.ndim != 1 or grid.size == 0 or not np.all(np.isfinite(grid)):
        raise InputError("theta2_grid", theta2_grid, "must be a non-empty 1-D sequence of finite angles (rad)")
    if np.any(np.diff(grid) <= 0):
        raise InputError("theta2_grid", grid.tolist(), "must be strictly increasing")
    lo, hi = arm.parameters.limits.theta2
    for k, g in enumerate(grid):
        if not lo <= g <= hi:
            raise InputError(f"theta2_grid[{k}]", float(g), f"must lie in the joint range [{lo:.4g}, {hi:.4g}] rad")
    designs = tuple(design_lqr(arm, theta_ref=th_ref, theta=(th_ref[0], g), Q=Q, R=R, discrete=discrete,
                               rate=rate, transition=None) for g in grid)
    gains = np.array([d.gain for d in designs])
    x_ref = _x_ref(arm, th_ref)
    near = int(np.argmin(np.abs(grid - th_ref[1])))
    tr = resolve_transition(arm, (th_ref[0], grid[near]), transition, gain=gains[near], rate=rate)
    ctrl = ScheduledFeedback(grid, gains, x_ref, transition=tr, **_holding_table(arm, th_ref, grid))
    return ScheduledDesign(theta2_grid=grid, gains=gains, designs=designs, controller=ctrl, x_ref=x_ref,
                           rate=float(rate), arm=arm)


def _holding_table(arm, th_ref, grid) -> dict:
    """``holding_grid`` (rad) and ``holding`` (N m) of :class:`ScheduledFeedback`: the holding
    torques at ``(th_ref[0], g)`` for the grid's elbow angles and the set-point's; empty without gravity."""
    if arm.parameters.gravity == (0.0, 0.0):
        return {}
    g = np.unique(np.append(grid, th_ref[1]))
    return {"holding_grid": g, "holding": np.array([arm.equilibrium((th_ref[0], v))[1] for v in g])}
