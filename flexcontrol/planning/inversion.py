"""Nonlinear stable inversion of the tip output, with torque limits and a deflection bound.

The tip of a flexible arm is a non-minimum-phase output: inverting it causally blows up.
:func:`plan_inversion` computes, for a desired rest-to-rest tip path, the joint torques and the
full state trajectory (joint angles and deflections) that make the tip follow it on the full
nonlinear model, by **stable inversion**: a non-causal solution with a pre-actuation interval
before the tip starts moving and a post-actuation interval after it stops.

The problem is a structured nonlinear least-squares problem in multiple shooting
(:mod:`flexcontrol.planning.problem`): a cubic-spline torque held on the controller grid, the
states at the shooting nodes, exact sparse sensitivities through the RK4 stages
(:mod:`flexcontrol.planning.shooting`), boundary conditions of stable inversion from the zero
dynamics at both ends (:mod:`flexcontrol.planning.linear_inversion`), a high-pass penalty that
keeps the zero-dynamics oscillation out of the torque, and the torque limits and the model's
deflection bound as exact penalties of inequality constraints. It is solved by Gauss-Newton with
Levenberg-Marquardt damping (:mod:`flexcontrol.planning.solver`).

Why this formulation. Exact tip constraints at every sample (finite-difference collocation,
trapezoidal collocation, shooting with held torques) give square systems that are numerically
singular for this arm: torque on joint 1 barely accelerates the tip directly (``C A B`` has a
singular value 1e-5 of the other), so over one sample the tip behaves as an output of higher
relative degree, the sampled inverse has zeros outside the unit circle and its solutions
alternate in sign. A smooth torque with fewer unknowns than tip samples has no such spurious
solution. The zero dynamics also has an undamped pair (about +-118j rad/s on the benchmark arm)
which a move excites; the end condition asks for rest and the high-pass penalty removes the
residual ripple, at a tip cost of microns that the plan reports.

Why the timing is free by default (``retime=True``). Along a fast move the smaller singular
value of the tip's decoupling matrix ``J B^-1 Q`` is proportional to the first link's
deflection (about 0.03 per 0.07 m on the benchmark arm, zero at rest): each time the deflection
passes through zero the tip loses a direction it can be accelerated in, and tracking a *fixed*
timing law through it asks for torque spikes (on the benchmark's 0.41 m line in 1.5 s the best
smooth torque misses the septic law by 0.56 mm; without the smoothness penalty it reaches
0.04 mm with 1100 N m). Shifting the timing along the same trace by a few milliseconds
(:mod:`flexcontrol.planning.retiming`: same start and end times, at rest, velocity to jerk zero
at both ends) removes the conflict: the same move converges to 8 um with 0.83 N m. The plan's
``tip_ref`` is the retimed reference and ``info["max_time_shift_s"]`` the largest shift;
``retime=False`` keeps the timing law exactly (for comparisons against one desired tip(t)).

Starting points: the linear stable inversion and rigid computed torque (the one with the lower
cost), or a given plan retimed to the new duration. A fast move whose direct solve fails is
reached by continuation from a slower one. An infeasible move ends with a diagnosis naming the
binding limit; :func:`shortest_duration` searches the move time for the shortest feasible one.

Examples
--------
>>> import math
>>> from flexcontrol import Arm
>>> from flexcontrol.planning.paths import line
>>> c = math.cos(math.pi / 4)
>>> plan = plan_inversion(Arm.from_preset(), line((0.4 * c, 0.4 * c), (0.8 * c, 0.8 * c), 1.5))
>>> plan.success, plan.residual < 1e-4, plan.t_pre > 0
(True, True, True)
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.planning._checks import (check_path, gravity_on, held_rest, integer_at_least, nonnegative, positive,
                                         rest_state)
from flexcontrol.planning.linear_inversion import boundary_rows, plan_linear, tail_time
from flexcontrol.planning.paths import TipPath, rigid_joint_path
from flexcontrol.planning.plan import FeedforwardPlan
from flexcontrol.planning.problem import ShootingProblem, spline_basis
from flexcontrol.planning.shooting import discrete_model
from flexcontrol.planning.solver import SOLVERS

__all__ = ["InversionOptions", "plan_inversion", "continuation", "deflection_matrix", "DEFLECTION_MARGIN"]

#: Default deflection bound of a plan as a fraction of the simulator's validity bound
#: (:data:`flexcontrol.model.arm.DEFAULT_MAX_DEFLECTION` x link length): a plan at the validity
#: bound itself is stopped by the first micron of tracking error on any plant.
DEFLECTION_MARGIN = 0.9


@dataclass(frozen=True)
class InversionOptions:
    """Settings of :func:`plan_inversion` (SI units; see its docstring)."""

    dt: float = 1e-3
    tol: float = 1e-4
    elbow: str = "positive"
    knot_spacing: float = 0.02
    segment: float = 0.02
    max_iter: int = 40
    tip_tol: float = 1e-4
    defect_tol: float = 1e-5
    smoothing: float = 1e-2
    hf_cutoff: float = 10.0
    constraint_weight: float = 100.0
    limit_weight: float = 100.0
    end_rest: float = 1.0
    substeps: int | None = None
    max_prepost: float = 1.0
    torque_limit: tuple | None = None
    max_deflection: float | None = None
    continuation: bool = False
    solver: str = "sqp"
    retime: bool = True
    retime_spacing: float = 0.1

    def __post_init__(self):
        for name in ("dt", "knot_spacing", "segment", "tip_tol", "defect_tol", "constraint_weight",
                     "limit_weight", "max_prepost", "hf_cutoff", "retime_spacing"):
            positive(name, getattr(self, name))
        if isinstance(self.tol, bool) or not isinstance(self.tol, (int, float)) or not 0 < self.tol < 1:
            raise InputError("tol", self.tol, "must lie in (0, 1)")
        nonnegative("end_rest", self.end_rest)
        nonnegative("smoothing", self.smoothing)
        integer_at_least("max_iter", self.max_iter, 1)
        if self.substeps is not None:
            integer_at_least("substeps", self.substeps, 1)
        for name in ("retime", "continuation"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(name, getattr(self, name), "must be True or False")
        if self.solver not in SOLVERS:
            raise InputError("solver", self.solver, f"is not a solver (known: {', '.join(SOLVERS)})")
        if self.elbow not in ("positive", "negative"):
            raise InputError("elbow", self.elbow, "must be 'positive' or 'negative' (sign of theta2)")
        if self.torque_limit is not None:
            lim = np.asarray(self.torque_limit, dtype=float)
            if lim.shape != (2,) or not np.all(lim > 0) or not np.all(np.isfinite(lim)):
                raise InputError("torque_limit", self.torque_limit, "must be two torques > 0 in N m")
        if self.max_deflection is not None and not 0 < positive("max_deflection", self.max_deflection) < 1:
            raise InputError("max_deflection", self.max_deflection, "must lie in (0, 1) (fraction of link length)")


def deflection_matrix(arm) -> np.ndarray:
    """``Phi`` (nq - 2, 2): each link's tip deflection is ``q[2:] @ Phi[:, i]``, m."""
    m1, m2 = arm.modes
    phi = np.zeros((arm.nq - 2, 2))
    phi[:m1.n, 0] = m1.phi_e
    phi[m1.n:, 1] = m2.phi_e
    return phi


def _consistent_guess(dm, p, v, deflections, deflection_rates, theta0):
    """Joint angles and rates that put the tip exactly on ``p`` with velocity ``v`` for given
    deflections (vectorised Newton steps from the rigid solution ``theta0``)."""
    q = np.hstack([theta0, deflections])
    for _ in range(10):
        tip, Jq = dm.tip(q)
        err = p - tip
        q[:, :2] += np.linalg.solve(Jq[:, :, :2], err[..., None])[..., 0]
        if np.max(np.abs(err)) < 1e-13:
            break
    _, Jq = dm.tip(q)
    rhs = v - np.einsum("nij,nj->ni", Jq[:, :, 2:], deflection_rates)
    thd = np.linalg.solve(Jq[:, :, :2], rhs[..., None])[..., 0]
    return q, np.hstack([thd, deflection_rates])


@dataclass
class _Setup:
    """The problem of one move on its grid, with the data the guesses and reports need."""

    problem: ShootingProblem
    t: np.ndarray
    t_pre: float
    t_post: float
    v: np.ndarray
    th_path: np.ndarray
    Le: np.ndarray
    zeros: tuple
    substeps: int
    torque_limit: object
    deflection_limit: np.ndarray
    u_end: np.ndarray | None = None     # holding torques at the end under gravity, N m


def _setup(arm, path: TipPath, o: InversionOptions) -> _Setup:
    from flexcontrol.model.arm import DEFAULT_MAX_DEFLECTION
    from flexcontrol.linear.system import linearize_matrices

    nq, dt, T = arm.nq, o.dt, path.duration
    th_ends = rigid_joint_path(arm.lengths, path, [0.0, T], elbow=o.elbow)[0]
    held = None
    if gravity_on(arm):     # rest under gravity: the deflected equilibria with the tip at the path's ends
        held = [held_rest(arm, pt, th) for pt, th in zip((path.start, path.end), th_ends)]
        th_ends = np.array([x[:2] for x, _ in held])
    Ls, z_start = boundary_rows(arm, th_ends[0], "unstable")
    Le, z_end = boundary_rows(arm, th_ends[1], "stable")
    L = max(1, int(round(o.segment / dt)))
    t_pre = math.ceil(tail_time(z_start, "unstable", o.tol, o.max_prepost) / dt) * dt
    n_move = int(math.ceil((t_pre + T + tail_time(z_end, "stable", o.tol, o.max_prepost)) / dt - 1e-9))
    t = np.arange(int(math.ceil(n_move / L)) * L + 1) * dt
    p, v, _ = path.evaluate(t - t_pre)
    lm0 = linearize_matrices(arm, theta=tuple(th_ends[0]), outputs=("tip",))
    substeps = o.substeps
    if substeps is None:  # RK4 with |lambda h| <= 0.6 on the fastest vibration mode (checked by the tests)
        substeps = max(1, int(math.ceil(np.max(np.abs(np.linalg.eigvals(lm0.A))) * dt / 0.6)))
    xs, xe = (rest_state(arm, th_ends[0]), rest_state(arm, th_ends[1])) if held is None else (held[0][0], held[1][0])
    end_rows = np.vstack([Le, np.eye(2 * nq) * o.end_rest]) if o.end_rest > 0 else Le
    Bm = spline_basis(t[:-1] + 0.5 * dt, float(t[-1]), o.knot_spacing)
    ulim = o.torque_limit if o.torque_limit is not None else arm.parameters.limits.torque
    frac = DEFLECTION_MARGIN * DEFAULT_MAX_DEFLECTION if o.max_deflection is None else o.max_deflection
    wmax = frac * np.asarray(arm.lengths)
    warp = None
    if o.retime:
        from flexcontrol.planning.retiming import TimeWarp

        warp = TimeWarp(path, t - t_pre, spacing=o.retime_spacing)
    problem = ShootingProblem(discrete_model(arm, dt, substeps), p, L, Bm, xs, xe, np.eye(2 * nq),
                              end_rows, deflection_matrix(arm), ulim, wmax, o.constraint_weight, o.smoothing,
                              o.limit_weight, o.hf_cutoff, warp=warp)
    th_path = rigid_joint_path(arm.lengths, path, t - t_pre, elbow=o.elbow)[0]
    return _Setup(problem, t, t_pre, float(t[-1] - t_pre - T), v, th_path, Le, (z_start, z_end), substeps,
                  ulim, wmax, None if held is None else held[1][1])


def _guess(s: _Setup, plan: FeedforwardPlan, move: float):
    """Unknowns from ``plan`` retimed to this move (amplitudes scaled as for a rigid arm: torques and
    deflections by the squared speed ratio)."""
    pb = s.problem
    nq = pb.nq
    r = plan.move_duration / move
    tm = s.t - s.t_pre
    tau = np.where(tm < 0, tm, np.where(tm < move, tm * r, tm - move + plan.move_duration)) + plan.t_pre
    X = plan.reference(tau)
    U = plan.feedforward(np.clip(0.5 * (tau[:-1] + tau[1:]), 0.0, plan.t[-1])) * r * r
    q, qd = _consistent_guess(pb.dm, pb.p, s.v, X[:, 2:nq] * r * r, X[:, nq + 2:] * r ** 3, s.th_path)
    Bm = pb.Bm
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    C = spsolve((Bm.T @ Bm + 1e-12 * sp.eye(pb.nc)).tocsc(), Bm.T @ U)
    return np.concatenate([np.hstack([q, qd])[pb.nodes].ravel(), np.asarray(C).ravel(), np.zeros(pb.nw)])


def _solve(arm, s: _Setup, path, o: InversionOptions, initial, gn_first: bool = False):
    """Best of the starting points, then the iteration: the SQP, and the damped iteration from the
    same start if the SQP fails without being stationary. ``gn_first`` (the shortest-duration
    search) runs the damped iteration first and the SQP only if it fails: a trial then converges
    whenever either would, and fails only if the default order fails too.

    A solve under torque limits that fails is tried once more without them: the limit rows rank
    the starting points by their torque spikes, not by how near they are to the move, and their
    kinks stall the iteration. A plan found that way which keeps every torque within its limit
    solves the limited problem as well (its limit rows are zero), so it is returned; otherwise
    the limited solve's failure stands."""
    from flexcontrol.planning.baselines import computed_torque_plan

    if initial is not None:
        starts = [_guess(s, initial, path.duration)]
    else:
        starts = [_guess(s, computed_torque_plan(arm, path, dt=o.dt, elbow=o.elbow), path.duration)]
        try:
            starts.append(_guess(s, plan_linear(arm, path, dt=o.dt, tol=o.tol, elbow=o.elbow), path.duration))
        except InputError:
            pass
    kw = dict(max_iter=o.max_iter, tip_tol=o.tip_tol, defect_tol=o.defect_tol, limit_tol=_limit_tol(s))
    res = _iterate(s.problem, starts, o.solver, gn_first, kw)
    if res.status == "converged" or s.problem.umax is None:
        return res
    free = copy.copy(s.problem)
    free.umax = None
    res_free = _iterate(free, starts, o.solver, gn_first, kw)
    if res_free.status == "converged" and np.all(np.abs(res_free.ev.U) <= s.problem.umax):
        ev = s.problem.evaluate(res_free.ev.w)   # the same residuals: no torque beyond its limit
        return dataclasses.replace(res_free, ev=ev)
    return res


def _iterate(problem, starts, solver: str, gn_first: bool, kw: dict):
    """The iteration of :func:`_solve` on ``problem`` from the best of ``starts``."""
    costs = [problem.evaluate(w).cost for w in starts]
    costs = [c if np.isfinite(c) else np.inf for c in costs]
    w0 = starts[int(np.argmin(costs))]
    if solver != "sqp":
        return SOLVERS[solver](problem, w0, **kw)
    # the exact-penalty limit rows are not smooth; the damped iteration copes with a start far
    # outside the limits, where full SQP steps fail, and with a move that rides a limit
    if gn_first:
        res2 = SOLVERS["gauss-newton"](problem, w0, **kw)
        if res2.status == "converged":
            return res2
        res = SOLVERS["sqp"](problem, w0, **kw)
    else:
        res = SOLVERS["sqp"](problem, w0, **kw)
        if res.status in ("converged", "stationary"):
            return res
        res2 = SOLVERS["gauss-newton"](problem, w0, **kw)
    if res2.status == "converged" or (res.status == "diverged" and res2.status != "diverged"):
        return res2
    return res


def _limit_tol(s: _Setup) -> float:
    """Accepted limit excess: 0.1 % of the smallest torque limit (N m), or 1e-3 N m."""
    return 1e-3 * (min(s.torque_limit) if s.torque_limit is not None else 1.0)


def _binding(s: _Setup, ev) -> list[str]:
    """The limits the iterate touches (within 0.5 %), as phrases naming joint/link, value and time."""
    out = []
    tm = s.t[:-1] - s.t_pre
    if s.torque_limit is not None:
        for j in range(2):
            u = np.abs(ev.U[:, j])
            lim = float(s.torque_limit[j])
            if np.max(u) >= 0.995 * lim:
                k = int(np.argmax(u))
                out.append(f"torque limit of joint {j + 1} ({lim:g} N m, reached at t = {tm[k]:.3f} s)")
    for i in range(2):
        d = np.abs(ev.defl[:, i])
        if np.max(d) >= 0.995 * s.deflection_limit[i]:
            k = int(np.argmax(d))
            out.append(f"deflection bound of link {i + 1} ({s.deflection_limit[i]:.4g} m, reached at "
                       f"t = {s.t[k] - s.t_pre:.3f} s)")
    if ev.rate_excess > 1e-3:
        out.append(f"the retiming's slowest rate ({s.problem.warp.min_rate:g} of the timing law's)")
    return out


def _singularity(s: _Setup, ev) -> str:
    """Where the tip error is largest, how near singular the tip's decoupling matrix ``J B^-1 Q``
    is (the tip loses relative degree 2 there and an exact inverse needs unbounded torque)."""
    pb = s.problem
    nq = pb.nq
    X = np.nan_to_num(ev.X)
    k = int(np.argmax(np.linalg.norm(pb.dm.tip(X[:, :nq])[0] - ev.p, axis=1)))
    B, _, _, _ = pb.dm.ev.idj(X[k:k + 1, :nq], X[k:k + 1, nq:], np.zeros((1, nq)))
    J = pb.dm.tip(X[k:k + 1, :nq])[1][0]
    sv = np.linalg.svd(J @ np.linalg.solve(B[0], pb.dm.Q), compute_uv=False)
    return (f"largest tip error at t = {s.t[k] - s.t_pre:.3f} s, where the tip's decoupling matrix J B^-1 Q has "
            f"singular values {sv[0]:.3g} and {sv[1]:.3g} (deflection of link 1 {ev.defl[k, 0]:.4g} m)")


def _make_plan(arm, path, s: _Setup, o: InversionOptions, res, started: float) -> FeedforwardPlan:
    ev = res.ev
    X = ev.X
    binding = _binding(s, ev)
    ok = res.status == "converged" and bool(np.all(np.isfinite(X)))
    status = res.status if ok or not (binding or res.status == "stationary") else "infeasible"
    u_ff = np.vstack([ev.U, np.zeros((1, 2)) if s.u_end is None else s.u_end[None]])
    if s.torque_limit is not None:  # the exact penalty leaves excesses below the accepted tolerance
        u_ff = np.clip(u_ff, -np.asarray(s.torque_limit), np.asarray(s.torque_limit))
    Xn, _ = s.problem.split(ev.w)
    end_bc = float(np.max(np.abs(s.Le @ (Xn[-1] - s.problem.xe))))
    if ok:
        msg = (f"converged in {res.iterations} iterations: largest tip error {ev.tip_error:.1e} m on the model, "
               f"segment mismatch {ev.defect:.1e}, end-condition residual {end_bc:.1e}")
    else:
        X, u_ff = np.nan_to_num(X), np.nan_to_num(u_ff)
        msg = (f"{status} after {res.iterations} iterations (limit {o.max_iter}): largest tip error "
               f"{ev.tip_error:.2e} m (tolerance {o.tip_tol:g} m), segment mismatch {ev.defect:.2e} "
               f"(tolerance {o.defect_tol:g})")
        if binding:
            msg += "; binding: " + ", ".join(binding)
        elif res.status == "stationary":
            msg += ("; binding: the tip tolerance: no smooth torque tracks the path closer with the dynamics "
                    "met (the constrained optimum), " + _singularity(s, ev))
        else:
            msg += "; no limit binds; " + _singularity(s, ev)
    z_start, z_end = s.zeros
    info = {"zeros_start": [[float(c.real), float(c.imag)] for c in z_start],
            "zeros_end": [[float(c.real), float(c.imag)] for c in z_end],
            "dt": o.dt, "tol": o.tol, "elbow": o.elbow, "knot_spacing": o.knot_spacing, "segment": s.problem.L * o.dt,
            "substeps": s.substeps, "smoothing": o.smoothing, "tip_tol": o.tip_tol, "defect_tol": o.defect_tol,
            "residual_history": res.tip_history, "defect_history": res.defect_history,
            "end_condition_residual": end_bc, "binding": binding,
            "torque_limit": None if s.torque_limit is None else [float(v) for v in s.torque_limit],
            "deflection_limit_m": [float(v) for v in s.deflection_limit],
            "peak_deflection_m": [float(v) for v in np.max(np.abs(ev.defl), axis=0)],
            "tip_rms_m": float(np.sqrt(np.mean(np.sum((ev.p - s.problem.dm.tip(X[:, :arm.nq])[0]) ** 2, 1)))),
            "retimed": bool(s.problem.nw), "max_time_shift_s": float(np.max(np.abs(ev.shift))),
            "max_path_shift_m": float(np.max(np.linalg.norm(ev.p - s.problem.p, axis=1))),
            "model": str(getattr(arm, "model", "explicit")), "modes": [int(m.n) for m in arm.modes]}
    if s.u_end is not None:
        info["holding_torque_end"] = [float(v) for v in s.u_end]
    plan = FeedforwardPlan(t=s.t, u_ff=u_ff, x_ref=X, tip_ref=ev.p, t_pre=s.t_pre, t_post=s.t_post,
                           move_duration=path.duration, method="inversion", success=ok, status=status, message=msg,
                           iterations=res.iterations, residual=ev.tip_error,
                           solve_time=time.perf_counter() - started, info=info)
    plan.info["high_frequency_fraction"] = plan.high_frequency_fraction(10.0)
    return plan


def plan_inversion(arm, path: TipPath, *, initial: FeedforwardPlan | None = None,
                   options: InversionOptions | None = None, **settings) -> FeedforwardPlan:
    """Nonlinear stable inversion of a tip path on the full model (see the module docstring).

    Parameters
    ----------
    arm : Arm
        Design model.
    path : TipPath
        Desired rest-to-rest tip motion.
    initial : FeedforwardPlan, optional
        Starting point (any plan of the same arm, retimed to ``path.duration``); default the
        better of the linear stable inversion and rigid computed torque.
    options : InversionOptions, optional
        All settings; keyword ``settings`` override its fields: ``dt`` (torque hold period and
        tip sample spacing, s), ``tol`` (relative size of the neglected pre/post-actuation tails),
        ``elbow``, ``knot_spacing`` (torque spline, s), ``segment`` (shooting segment, s),
        ``max_iter``, ``tip_tol`` (m), ``defect_tol``, ``smoothing`` (weight of the torque's
        content above ``hf_cutoff`` Hz, m^2 / (N m)^2), ``constraint_weight``, ``limit_weight``,
        ``end_rest``, ``substeps`` (RK4 steps per hold period), ``max_prepost`` (s), ``retime``
        (let the planner shift the timing along the path, default True; ``retime_spacing``: knot
        spacing of the shift, s), ``solver``
        (``"sqp"``: segment joins and boundary conditions as constraints; ``"gauss-newton"``:
        as weighted residuals),
        ``torque_limit`` ((2,) N m; default the arm's ``limits.torque``), ``max_deflection``
        (fraction of link length; default :data:`DEFLECTION_MARGIN` times the validity bound the
        simulator enforces, so that a replay on a plant that is not the design model has room for
        its tracking error before it is stopped ``model-invalid``), ``continuation``.

    Returns
    -------
    FeedforwardPlan
        ``method="inversion"``; ``success`` and ``status``: ``"converged"``, ``"infeasible"``
        (a limit binds; ``info["binding"]`` names it), ``"not-converged"``, ``"stalled"`` or
        ``"diverged"``; ``residual`` (largest tip error on the model at the samples, m);
        ``info["residual_history"]``, ``info["tip_rms_m"]``, ``info["peak_deflection_m"]``,
        ``info["max_time_shift_s"]`` and ``info["max_path_shift_m"]`` (the retiming, s and m along
        the path; ``tip_ref`` is the retimed reference).

    Raises
    ------
    InputError
        Before any solve if the path leaves the workspace, comes near a singularity or leaves the
        joint ranges, or for a bad setting.
    """
    import dataclasses

    started = time.perf_counter()
    try:
        o = dataclasses.replace(options or InversionOptions(), **settings)
    except TypeError as err:
        raise InputError("settings", sorted(settings), f"has an unknown option ({err})") from None
    if initial is not None and not isinstance(initial, FeedforwardPlan):
        raise InputError("initial", type(initial).__name__, "must be a FeedforwardPlan")
    plan = _attempt(arm, path, o, initial, started)
    if not plan.success and plan.status != "infeasible" and o.continuation and initial is None:
        plan = continuation(arm, path, o, started) or plan
    return plan


def _attempt(arm, path, o, initial, started, gn_first=False):
    check_path(arm, path, o.elbow, o.dt)
    s = _setup(arm, path, o)
    return _make_plan(arm, path, s, o, _solve(arm, s, path, o, initial, gn_first), started)


def _plan(arm, path, o, initial=None, gn_first=False):
    """:func:`plan_inversion` of ``path`` with ``o`` but no continuation (one attempt; the damped
    iteration first with ``gn_first``, see :func:`_solve`)."""
    return _attempt(arm, path, dataclasses.replace(o, continuation=False), initial, time.perf_counter(), gn_first)


def continuation(arm, path: TipPath, options, started: float | None = None, *, factor: float = 1.25,
                 max_slower: int = 4):
    """Plan ``path`` by continuation from slower moves; the plan, or None if no slower move
    (up to ``factor ** max_slower`` times longer) converges either."""
    started = time.perf_counter() if started is None else started
    T = path.duration
    durations, plan = [], None
    for k in range(1, max_slower + 1):
        durations.append(T * factor ** k)
        plan = _plan(arm, path.retimed(durations[-1]), options)
        if plan.success:
            break
    if plan is None or not plan.success:
        return None
    for Tk in [T * factor ** j for j in range(len(durations) - 1, 0, -1)] + [T]:
        nxt = _plan(arm, path.retimed(Tk), options, initial=plan)
        durations.append(Tk)
        if not nxt.success:
            return nxt if Tk == T else None
        plan = nxt
    info = dict(plan.info, continuation=[round(d, 6) for d in durations])
    return dataclasses.replace(plan, solve_time=time.perf_counter() - started, info=info)
