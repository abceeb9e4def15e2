"""The multiple-shooting NLP of an :class:`~flexcontrol.mpc.problem.MPCProblem` for IPOPT (CasADi).

Variables ``w = (vec X, vec U, slacks)``, parameters ``(x0, u_prev, vec Xr, vec Ur)``; the
constraints are the shooting equations, the torque-rate limits and the bounded outputs of
:meth:`~flexcontrol.mpc.problem.MPCConstraints.output_bounds` (soft ones with slacks and the
exact penalty). Torque limits are variable bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flexcontrol.mpc.base import rk4_step_function
from flexcontrol.mpc.problem import MPCProblem

__all__ = ["ShootingNLP", "build_nlp"]


@dataclass(frozen=True, eq=False)
class ShootingNLP:
    """A built NLP: the CasADi solver, its bounds and the variable layout."""

    solver: Any
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    iu: int
    nw: int


def _cost(p: MPCProblem, X, U, x0, up, Xr, Ur):
    import casadi as ca

    nq = p.arm.nq
    W, R = ca.DM(p.cost_weight), ca.DM(p.weights.torque * p.dt)
    Sd, Pt = ca.DM(p.weights.torque_rate / p.dt), ca.DM(p.terminal)
    tip = p.arm.casadi_function("tip_position")

    def z(xk):
        y = xk[:2] if p.output == "joints" else tip(xk[:nq])
        return ca.vertcat(y, xk[2:])

    J = 0
    Uprev = ca.horzcat(up, U[:, :-1])
    for k in range(p.horizon):
        e = z(X[:, k]) - z(Xr[:, k])
        eu = U[:, k] - Ur[:, k]
        du = U[:, k] - Uprev[:, k]
        J += p.dt * ca.bilin(W, e, e) + ca.bilin(R, eu, eu) + ca.bilin(Sd, du, du)
    eN = X[:, -1] - Xr[:, -1]
    return J + ca.bilin(Pt, eN, eN), Uprev


def _output_rows(p: MPCProblem, X, g, lbg, ubg):
    """Rows of the bounded outputs; returns the slack variables and their penalty."""
    import casadi as ca

    N, c = p.horizon, p.constraints
    slacks, J = [], 0
    for nm, lo, hi, soft in c.output_bounds():
        C = p.bound_matrix(nm)
        Y = ca.mtimes(ca.DM(C), X[:, 1:])
        lo, hi = p.bound_limits(nm, lo, hi)
        m = C.shape[0]
        if soft:
            S = ca.MX.sym(f"s_{nm}", m, N)
            g += [ca.vec(Y + S), ca.vec(Y - S)]
            lbg += [np.tile(lo, N), np.full(m * N, -math.inf)]
            ubg += [np.full(m * N, math.inf), np.tile(hi, N)]
            J += c.penalty * ca.sum1(ca.vec(S)) + c.penalty_quadratic * ca.sumsqr(S)
            slacks.append(ca.vec(S))
        else:
            g.append(ca.vec(Y))
            lbg.append(np.tile(lo, N))
            ubg.append(np.tile(hi, N))
    return slacks, J


def build_nlp(p: MPCProblem, rk4_steps: int, options: dict) -> ShootingNLP:
    """Build the NLP once (CasADi MX graph, IPOPT with ``options``)."""
    import casadi as ca

    N, nx, nu = p.horizon, p.nx, 2
    c = p.constraints
    x_next = rk4_step_function(p.arm, p.dt, rk4_steps, jacobians=False)
    X, U = ca.MX.sym("X", nx, N + 1), ca.MX.sym("U", nu, N)
    x0, up = ca.MX.sym("x0", nx), ca.MX.sym("u_prev", nu)
    Xr, Ur = ca.MX.sym("Xr", nx, N + 1), ca.MX.sym("Ur", nu, N)
    J, Uprev = _cost(p, X, U, x0, up, Xr, Ur)
    g = [X[:, 0] - x0, ca.vec(X[:, 1:] - x_next.map(N)(X[:, :-1], U))]
    lbg = [np.zeros(nx * (N + 1))]
    ubg = [np.zeros(nx * (N + 1))]
    if c.torque_rate is not None:
        g.append(ca.vec(U - Uprev))
        dm = np.asarray(c.torque_rate) * p.dt
        lbg.append(np.tile(-dm, N))
        ubg.append(np.tile(dm, N))
    slacks, Js = _output_rows(p, X, g, lbg, ubg)
    w = ca.vertcat(ca.vec(X), ca.vec(U), *slacks)
    par = ca.vertcat(x0, up, ca.vec(Xr), ca.vec(Ur))
    solver = ca.nlpsol("fc_nmpc", "ipopt", {"x": w, "p": par, "f": J + Js, "g": ca.vertcat(*g)}, options)
    nw = w.shape[0]
    lbx, ubx = np.full(nw, -math.inf), np.full(nw, math.inf)
    iu = nx * (N + 1)
    if c.torque is not None:
        um = np.asarray(c.torque)
        lbx[iu:iu + nu * N] = np.tile(-um, N)
        ubx[iu:iu + nu * N] = np.tile(um, N)
    lbx[iu + nu * N:] = 0.0  # slacks
    return ShootingNLP(solver=solver, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg),
                       iu=iu, nw=nw)
