"""Fixed-step discretisation of the arm's dynamics for optimal control and planning.

Examples
--------
>>> import casadi as ca
>>> from flexcontrol import Arm
>>> arm = Arm.from_preset()
>>> x, u = ca.SX.sym("x", 12), ca.SX.sym("u", 2)
>>> rk4(arm.casadi_function("ode"), x, u, 1e-3, 2).shape
(12, 1)
"""

from __future__ import annotations

__all__ = ["rk4"]


def rk4(ode, x, u, dt: float, steps: int):
    """State after ``dt`` s of ``steps`` classical Runge-Kutta steps with ``u`` held (ZOH).

    Parameters
    ----------
    ode : callable
        ``xdot = ode(x, u)`` (e.g. ``arm.casadi_function("ode")``), SI units.
    x, u : CasADi expressions
        State (rad, m, rad/s, m/s) and joint torques (N m).
    dt : float
        Interval, s.
    steps : int
        RK4 steps within the interval.
    """
    h = dt / steps
    xk = x
    for _ in range(steps):
        k1 = ode(xk, u)
        k2 = ode(xk + 0.5 * h * k1, u)
        k3 = ode(xk + 0.5 * h * k2, u)
        k4 = ode(xk + h * k3, u)
        xk = xk + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return xk
