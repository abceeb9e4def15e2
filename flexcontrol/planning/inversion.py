"""Inversion-based tip-trajectory planning, and rigid-arm baselines.

The tip of a flexible arm is a non-minimum-phase output: inverting it causally blows up.
:func:`plan_inversion` computes, for a desired rest-to-rest tip path, the joint torques and the
full state trajectory (joint angles and deflections) that make the tip follow it, by **stable
inversion**: a non-causal solution with a pre-actuation interval before the tip starts moving and
a post-actuation interval after it stops.

Two stages:

1. :func:`plan_linear` -- linear stable inversion (Devasia, Chen & Paden 1996) about the
   configuration at the middle of the path. In normal form the tip chain ``xi = (y, y')`` is
   prescribed and the zero dynamics ``eta' = A_eta eta + A_xi xi_d(t)`` (eigenvalues = the
   transmission zeros) are split into modes: stable ones are integrated forward from rest,
   unstable ones backward from rest at the end (exact exponential integration, forcing linear
   between samples). The slowest unstable (stable) zero sets the pre- (post-) actuation time
   for a tolerance: ``T = ln(1 / tol) / min |Re z|``.
2. :func:`plan_inversion` -- nonlinear stable inversion on the full model, started from the
   linear plan: a multiple-shooting nonlinear least-squares problem whose unknowns are a
   cubic-spline torque (held on the controller grid, as a sampled controller applies it) and the
   states at the shooting nodes; the tip must equal the path at every sample, with the
   boundary conditions of stable inversion (start on the unstable manifold of rest; end at
   rest, with the unstable zero-dynamics modes removed). Solved by Levenberg-Marquardt with
   exact sensitivities from CasADi and sparse normal equations.

Why this formulation. Exact tip constraints at every sample (finite-difference collocation in
``q``, trapezoidal collocation with the torque eliminated or kept, shooting with held torques)
give square systems that are numerically singular for this arm: the torque on joint 1 barely
accelerates the tip directly (``C A B`` has a singular value 1e-5 of the other), so over one
sample the tip behaves as an output of higher relative degree, the sampled inverse has zeros
outside the unit circle and its solutions alternate in sign from sample to sample. A smooth
torque parameterisation with fewer unknowns than tip samples has no such spurious solution;
the least-squares problem is well conditioned and its residual tip error on the model is a few
10 um. The zero dynamics also has an undamped pair (about +-118j rad/s on the benchmark arm),
which the move excites: a plan that only removes the unstable modes at the end leaves that
oscillation in the torques after the tip has stopped, and it becomes residual vibration when
the plan ends. The end condition therefore asks for rest (the least-squares fit shapes the
torque during the move to cancel the oscillation at a tip cost of microns).

:func:`computed_torque_plan` and :func:`joint_pd_plan` give the baselines on equal terms (same
plan object, same feedback): rigid-arm inverse dynamics with deflections frozen at zero along
the rigid inverse-kinematics path, and the same path tracked by feedback alone.

Time in a plan runs from 0 at the start of pre-actuation; the tip starts moving at ``t_pre``.

Examples
--------
>>> import math
>>> from flexcontrol import Arm
>>> from flexcontrol.planning.paths import line
>>> c = math.cos(math.pi / 4)
>>> plan = plan_linear(Arm.from_preset(), line((0.4 * c, 0.4 * c), (0.8 * c, 0.8 * c), 1.5))
>>> plan.success, round(plan.t_pre, 3) > 0
(True, True)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.io import atomic_path
from flexcontrol.planning.paths import TipPath, rigid_joint_path

__all__ = ["FeedforwardPlan", "PlanTracker", "plan_linear", "plan_inversion", "computed_torque_plan",
           "joint_pd_plan", "zero_dynamics", "feedback_gain", "track_plan", "tracking_errors", "PLANNERS"]

_ARRAYS = ("t", "u_ff", "x_ref", "tip_ref")


@dataclass(frozen=True, eq=False)
class FeedforwardPlan:
    """A planned motion: feedforward torques and the state trajectory they produce.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Plan time grid, s (0 = start of pre-actuation).
    u_ff : ndarray, shape (n, 2)
        Feedforward torques, N m, held from ``t[k]`` to ``t[k + 1]`` (last row repeats).
    x_ref : ndarray, shape (n, 2 nq)
        Reference state (rad, m, rad/s, m/s).
    tip_ref : ndarray, shape (n, 2)
        Desired tip position, m.
    t_pre, t_post : float
        Pre- and post-actuation intervals, s.
    move_duration : float
        Duration of the tip motion, s.
    method : str
        ``"inversion"``, ``"linear-inversion"``, ``"rigid-computed-torque"`` or ``"joint-pd"``.
    success, status, message
        Outcome (``status``: ``"converged"``, ``"not-converged"``, ...).
    iterations : int
        Solver iterations (0 for closed-form plans).
    residual : float
        Largest tip error of the plan on the model it was computed for, m.
    solve_time : float
        Wall time of planning, s.
    info : dict
        Further figures (zeros, boundary mismatch, settings).
    """

    t: np.ndarray
    u_ff: np.ndarray
    x_ref: np.ndarray
    tip_ref: np.ndarray
    t_pre: float
    t_post: float
    move_duration: float
    method: str
    success: bool = True
    status: str = "converged"
    message: str = ""
    iterations: int = 0
    residual: float = 0.0
    solve_time: float = 0.0
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in _ARRAYS:
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def duration(self) -> float:
        """Total plan duration (pre + move + post), s."""
        return float(self.t[-1] - self.t[0])

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def q0(self) -> np.ndarray:
        """Initial coordinates of the plan."""
        return self.x_ref[0, : self.x_ref.shape[1] // 2].copy()

    def reference(self, t) -> np.ndarray:
        """Reference state at time(s) ``t`` (linear interpolation; held outside the plan)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.stack([np.interp(t, self.t, self.x_ref[:, i]) for i in range(self.x_ref.shape[1])], axis=-1)
        return out

    def feedforward(self, t) -> np.ndarray:
        """Held feedforward torque at time(s) ``t``, N m (zero after the plan)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.clip(np.searchsorted(self.t, t + 1e-12, side="right") - 1, 0, len(self.t) - 1)
        u = self.u_ff[k].copy()
        u[t > self.t[-1] + 1e-12] = self.u_ff[-1] * 0.0 if self.method != "joint-pd" else 0.0
        return u

    def tracker(self, gain) -> "PlanTracker":
        """Feedforward plus state feedback around the plan: ``u = u_ff(t) - K (x - x_ref(t))``."""
        return PlanTracker(self, gain)

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write to NPZ (data only, atomic)."""
        import json

        p = Path(path)
        if p.suffix != ".npz":
            raise InputError("path", str(p), "must end in .npz")
        meta = json.dumps({k: getattr(self, k) for k in ("t_pre", "t_post", "move_duration", "method", "success",
                                                          "status", "message", "iterations", "residual",
                                                          "solve_time")} | {"info": self.info},
                          sort_keys=True, default=float)
        with atomic_path(p) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, t=self.t, u_ff=self.u_ff, x_ref=self.x_ref, tip_ref=self.tip_ref, meta=np.array(meta))
        return p

    @classmethod
    def load(cls, path: str | Path) -> "FeedforwardPlan":
        """Read a plan written by :meth:`save`."""
        import json

        try:
            with np.load(Path(path), allow_pickle=False) as z:
                arrays = {k: z[k] for k in _ARRAYS}
                meta = json.loads(str(z["meta"]))
        except (OSError, ValueError, KeyError) as err:
            raise InputError("plan", str(path), f"is not a plan file ({err})") from None
        return cls(**arrays, **meta)


class PlanTracker:
    """Controller ``u = u_ff(t) - K (x - x_ref(t))`` following a :class:`FeedforwardPlan`.

    Parameters
    ----------
    plan : FeedforwardPlan
    gain : array_like, shape (2, 2 nq)
        Feedback gain around the reference (e.g. a joint PD or LQR gain).
    """

    def __init__(self, plan: FeedforwardPlan, gain):
        K = np.array(gain, dtype=float)
        nx = plan.x_ref.shape[1]
        if K.shape != (2, nx) or not np.all(np.isfinite(K)):
            raise InputError("gain", K.shape, f"must be a finite (2, {nx}) matrix")
        self.plan, self.gain = plan, K

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        xr = self.plan.reference(t)[0]
        return self.plan.feedforward(t)[0] - self.gain @ (np.asarray(x, dtype=float) - xr)

    def reset(self) -> None:
        """Stateless."""


# ---------------------------------------------------------------------- linear inversion
def zero_dynamics(A, B, C):
    """Normal form of ``(A, B, C)`` with vector relative degree (2, 2).

    Returns
    -------
    dict
        ``T`` (coordinates ``[xi; eta] = T x`` with ``xi = (y, y')``), ``A_eta``, ``A_xi``
        (eta' = A_eta eta + A_xi xi), ``G = (C A B)^-1`` and the zeros (eigenvalues of ``A_eta``).
    """
    from scipy.linalg import null_space

    CAB = C @ A @ B
    if np.linalg.matrix_rank(CAB) < C.shape[0] or np.linalg.cond(CAB) > 1e12:
        raise InputError("output", "tip", "does not have relative degree 2 in both coordinates here (C A B singular)")
    if np.max(np.abs(C @ B)) > 1e-9 * np.max(np.abs(CAB)):
        raise InputError("output", "tip", "has a direct path from torque to velocity (C B != 0)")
    # eta = N x with N B = 0 (eta' is independent of u) and N orthogonal to C, so that
    # T = [C; C A; N] is well conditioned (C lies in the left null space of B since C B = 0)
    Z = null_space(B.T).T
    N = null_space((Z @ C.T).T).T @ Z
    T = np.vstack([C, C @ A, N])
    if np.linalg.cond(T) > 1e12:
        raise InputError("output", "tip", "normal-form transformation is singular at this configuration")
    Ti = np.linalg.inv(T)
    M = T[2 * C.shape[0]:] @ A @ Ti
    m = 2 * C.shape[0]
    A_xi, A_eta = M[:, :m], M[:, m:]
    return {"T": T, "Ti": Ti, "A_eta": A_eta, "A_xi": A_xi, "G": np.linalg.inv(CAB),
            "zeros": np.linalg.eigvals(A_eta)}


def _exp_integrate(lam: complex, g: np.ndarray, h: float, z0: complex) -> np.ndarray:
    """z' = lam z + g(t), g linear between samples (spacing h), from z0 at index 0."""
    e = np.exp(lam * h)
    if abs(lam * h) < 1e-8:
        p1, p2 = h, h / 2
    else:
        p1 = (e - 1.0) / lam
        p2 = (e - 1.0 - lam * h) / (lam**2 * h)
    z = np.empty(len(g), dtype=complex)
    z[0] = z0
    for k in range(len(g) - 1):
        z[k + 1] = e * z[k] + p1 * g[k] + p2 * (g[k + 1] - g[k])
    return z


def _times(t_pre, T, t_post, dt):
    n = int(math.ceil((t_pre + T + t_post) / dt - 1e-9))
    return np.arange(n + 1) * dt


def _check_path(arm, path, elbow, dt):
    if not isinstance(path, TipPath):
        raise InputError("path", type(path).__name__, "must be a TipPath (see flexcontrol.planning.paths)")
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise InputError("dt", dt, "must be a sample period > 0 in s")
    tt = np.linspace(0.0, path.duration, max(201, int(path.duration / 1e-3) + 1))
    th, _, _ = rigid_joint_path(arm.lengths, path, tt, elbow=elbow)
    lim = arm.parameters.limits
    for j, (lo, hi) in enumerate((lim.theta1, lim.theta2)):
        bad = np.flatnonzero((th[:, j] < lo) | (th[:, j] > hi))
        if len(bad):
            i = int(bad[0])
            raise InputError("path", f"t = {tt[i]:.4g} s", f"needs theta{j + 1} = {th[i, j]:.4g} rad outside the joint range [{lo:g}, {hi:g}]")


def _check_torque(arm, t, u, t_pre):
    lim = arm.parameters.limits.torque
    if lim is None:
        return
    over = np.abs(u) > np.asarray(lim)
    if np.any(over):
        k, j = np.argwhere(over)[0]
        raise InputError("path", f"t = {t[k] - t_pre:.4g} s", f"needs torque {u[k, j]:.4g} N m on joint {j + 1}, above the limit {lim[j]:g} N m")


def _rest_state(arm, theta):
    x = np.zeros(2 * arm.nq)
    x[:2] = theta
    return x


def plan_linear(arm, path: TipPath, *, dt: float = 2e-3, tol: float = 1e-3, elbow: str = "positive",
                theta=None, max_prepost: float = 2.0) -> FeedforwardPlan:
    """Linear stable inversion of the tip path about one configuration.

    Parameters
    ----------
    arm : Arm
    path : TipPath
        Desired rest-to-rest tip motion.
    dt : float
        Plan sample period, s.
    tol : float
        Relative size of the neglected pre/post-actuation tails; sets ``t_pre``/``t_post``.
    elbow : {"positive", "negative"}
        Elbow solution of the rigid inverse kinematics.
    theta : (float, float), optional
        Linearisation configuration, rad (default: the rigid solution at the path's middle).
    max_prepost : float
        Upper bound of the pre/post intervals, s.

    Returns
    -------
    FeedforwardPlan
        ``method="linear-inversion"``; ``info["zeros"]`` holds the zeros used.
    """
    from flexcontrol.linear.system import linearize_matrices

    started = time.perf_counter()
    _check_path(arm, path, elbow, dt)
    if not (0 < tol < 1):
        raise InputError("tol", tol, "must lie in (0, 1)")
    T = path.duration
    if theta is None:
        th_mid = rigid_joint_path(arm.lengths, path, [0.5 * T], elbow=elbow)[0][0]
    else:
        th_mid = np.asarray(theta, dtype=float)
    lm = linearize_matrices(arm, theta=tuple(th_mid), outputs=("tip",))
    zd = zero_dynamics(lm.A, lm.B, lm.C)
    z = zd["zeros"]
    re = z.real
    scale = np.max(np.abs(z))
    hyper = np.abs(re) > 1e-6 * scale  # centre (undamped) zeros: |Re z| is round-off
    unstable, stable = re[hyper & (re > 0)], re[hyper & (re < 0)]
    t_pre = min(max_prepost, math.log(1 / tol) / np.min(unstable)) if len(unstable) else 0.0
    t_post = min(max_prepost, math.log(1 / tol) / np.min(-stable)) if len(stable) else 0.0
    t_pre = math.ceil(t_pre / dt) * dt
    t_post = math.ceil(t_post / dt) * dt
    t = _times(t_pre, T, t_post, dt)
    p, v, a = path.evaluate(t - t_pre)
    y0 = lm.y
    xi = np.hstack([p - y0, v])  # (n, 4)
    g = xi @ zd["A_xi"].T  # (n, 8) forcing of eta
    lam, V = np.linalg.eig(zd["A_eta"])
    Vi = np.linalg.inv(V)
    gm = g @ Vi.T  # modal forcing (n, 8)
    zeta = np.empty_like(gm)
    for i, li in enumerate(lam):
        if li.real > 1e-6 * scale:  # unstable: backward from rest at the end
            zb = _exp_integrate(-li, -gm[::-1, i], dt, -gm[-1, i] / li)
            zeta[:, i] = zb[::-1]
        else:  # stable and centre modes: forward from rest at the start
            z0 = -gm[0, i] / li if abs(li) > 1e-12 * scale else 0.0
            zeta[:, i] = _exp_integrate(li, gm[:, i], dt, z0)
    eta = (zeta @ V.T).real
    dx = np.hstack([xi, eta]) @ zd["Ti"].T
    du = (a - dx @ (lm.C @ lm.A @ lm.A).T) @ zd["G"].T
    x_ref = lm.x + dx
    u_ff = lm.u + du
    tip_model = y0 + dx @ lm.C.T
    _check_torque(arm, t, u_ff, t_pre)
    resid = float(np.max(np.abs(tip_model - p)))
    info = {"zeros": [[float(c.real), float(c.imag)] for c in z], "theta_linearisation": th_mid.tolist(),
            "tol": tol, "dt": dt, "elbow": elbow}
    return FeedforwardPlan(t=t, u_ff=u_ff, x_ref=x_ref, tip_ref=p, t_pre=t_pre, t_post=t_post, move_duration=T,
                           method="linear-inversion", success=True, status="converged",
                           message=f"linear stable inversion about theta = {np.round(th_mid, 4).tolist()} rad",
                           iterations=0, residual=resid, solve_time=time.perf_counter() - started, info=info)


# ---------------------------------------------------------------------- nonlinear inversion
def _boundary_rows(arm, theta, keep: str):
    """Rows ``L`` (on the state deviation from rest at ``theta``) that annihilate the
    zero-dynamics modes of the tip output to be excluded at that end, and the zeros there.

    ``keep="unstable"`` (start of the plan): the state must lie on the unstable manifold of the
    rest configuration, so the stable and undamped modes are set to zero. ``keep="stable"``
    (end of the plan): the unstable modes are set to zero.
    """
    from flexcontrol.linear.system import linearize_matrices

    lm = linearize_matrices(arm, theta=tuple(theta), outputs=("tip",))
    zd = zero_dynamics(lm.A, lm.B, lm.C)
    lam, V = np.linalg.eig(zd["A_eta"])
    Lw = np.linalg.inv(V)  # left eigenvectors as rows
    scale = np.max(np.abs(lam))
    unstable = lam.real > 1e-6 * scale
    drop = ~unstable if keep == "unstable" else unstable
    rows = []
    Nmat = zd["T"][2 * lm.C.shape[0]:]  # eta = N x
    for i in np.flatnonzero(drop):
        li = Lw[i] @ Nmat
        if abs(lam[i].imag) > 1e-12 * scale:
            if lam[i].imag > 0:
                rows += [li.real, li.imag]
        else:
            rows.append(li.real)
    R = np.array(rows).reshape(-1, lm.A.shape[0])
    return R / np.linalg.norm(R, axis=1, keepdims=True), lam


def _tail_time(zeros, side: str, tol: float, cap: float) -> float:
    """Time for the slowest hyperbolic zero on ``side`` to decay by ``tol``, s."""
    re = np.real(zeros)
    scale = np.max(np.abs(zeros))
    sel = re > 1e-6 * scale if side == "unstable" else re < -1e-6 * scale
    if not np.any(sel):
        return 0.0
    return min(cap, math.log(1.0 / tol) / float(np.min(np.abs(re[sel]))))


def _consistent_guess(arm, p, v, deflections, deflection_rates, theta0):
    """Joint angles and rates that put the tip exactly on ``p`` with velocity ``v`` for given
    deflections (vectorised Newton steps from the rigid solution ``theta0``)."""
    nq = arm.nq
    n = len(p)
    tipf = arm.casadi_function("tip_position").map(n)
    jacf = arm.casadi_function("tip_jacobian").map(n)
    q = np.hstack([theta0, deflections])
    for _ in range(10):
        err = p - np.asarray(tipf(q.T)).T
        Jq = np.asarray(jacf(q.T)).reshape(2, n, nq).transpose(1, 0, 2)
        q[:, :2] += np.linalg.solve(Jq[:, :, :2], err[..., None])[..., 0]
        if np.max(np.abs(err)) < 1e-13:
            break
    Jq = np.asarray(jacf(q.T)).reshape(2, n, nq).transpose(1, 0, 2)
    rhs = v - np.einsum("nij,nj->ni", Jq[:, :, 2:], deflection_rates)
    thd = np.linalg.solve(Jq[:, :, :2], rhs[..., None])[..., 0]
    return q, np.hstack([thd, deflection_rates])


_FUNCTIONS: dict = {}


def _step_functions(arm, dt: float, substeps: int):
    """Compiled RK4 step of the arm under a held torque, its Jacobians, and the tip with its
    Jacobian (cached per parameter set and step)."""
    import casadi as ca

    from flexcontrol.sim.native import compile_function

    key = (repr(arm.parameters), float(dt), int(substeps))
    if key in _FUNCTIONS:
        return _FUNCTIONS[key]
    nx = 2 * arm.nq
    ode = arm.casadi_function("ode")
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", 2)
    from flexcontrol.sim.discretize import rk4

    xk = rk4(ode, x, u, dt, substeps)
    step = ca.Function("plan_zoh_step", [x, u], [xk])
    jac = ca.Function("plan_zoh_step_jac", [x, u], [ca.jacobian(xk, x), ca.jacobian(xk, u)])
    qs = ca.SX.sym("q", arm.nq)
    tip = arm.casadi_function("tip_position")(qs)
    tipj = ca.Function("plan_tip_jac", [qs], [tip, ca.jacobian(tip, qs)])
    # long unrolled steps compile slowly; CasADi's virtual machine evaluates them as well
    out = tuple(compile_function(f) if substeps <= 4 else f for f in (step, jac, tipj))
    _FUNCTIONS[key] = out
    return out


def _spline_basis(t_mid, t_end: float, spacing: float):
    """Cubic B-spline design matrix (clamped, uniform knots about ``spacing`` s apart), sparse."""
    from scipy.interpolate import BSpline

    m = max(1, int(math.ceil(t_end / spacing)))
    inner = np.linspace(0.0, t_end, m + 1)
    knots = np.concatenate([[0.0] * 3, inner, [t_end] * 3])
    return BSpline.design_matrix(np.clip(t_mid, 0.0, t_end), knots, 3).tocsr()


def _positive_number(name, val):
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val) or val <= 0:
        raise InputError(name, val, "must be a finite number > 0")
    return float(val)


def plan_inversion(arm, path: TipPath, *, dt: float = 1e-3, tol: float = 1e-4, elbow: str = "positive",
                   knot_spacing: float = 4e-3, segment: float = 0.02, max_iter: int = 15,
                   tip_tol: float = 1e-4, defect_tol: float = 1e-5, smoothing: float = 1e-7,
                   constraint_weight: float = 100.0, end_rest: float = 1.0, substeps: int | None = None, max_prepost: float = 1.0,
                   initial: FeedforwardPlan | None = None) -> FeedforwardPlan:
    """Nonlinear stable inversion of a tip path on the full model.

    The torque is a cubic spline (knots every ``knot_spacing``), held at its interval means on
    the controller grid ``dt``, exactly as a sampled controller applies it. The state follows
    by RK4 integration of the nonlinear model under the held torque, in shooting segments of
    ``segment`` s whose initial states are unknowns too (the open-loop arm drifts, so one long
    rollout would be badly conditioned). The unknowns solve a nonlinear least-squares problem:

    * the tip equals the desired path at every sample;
    * the segments join (weighted by ``constraint_weight``);
    * the boundary conditions of stable inversion hold: at the start of pre-actuation the state
      lies on the unstable manifold of rest at the start configuration (its stable and undamped
      zero-dynamics modes vanish) and the tip is at rest; at the end of post-actuation the
      unstable zero-dynamics modes at the end configuration vanish, and (weighted by
      ``end_rest``) the whole state is at rest, which removes the oscillation of the undamped
      zero-dynamics modes that would otherwise remain when the plan ends;
    * a small penalty on the spline's second differences (``smoothing``).

    It is solved by a Levenberg-Marquardt (damped Gauss-Newton) iteration with exact
    sensitivities and sparse normal equations, started from :func:`plan_linear` with the joint
    angles corrected so that the guess puts the tip on the path.

    Why not exact tip constraints at every sample: in this arm torque on joint 1 barely
    accelerates the tip directly (``C A B`` has one singular value 1e-5 of the other), so over
    one sample the tip responds to it as to an output of higher relative degree; the sampled
    system from held torque to tip then has zeros outside the unit circle, and a sample-wise
    exact inverse alternates in sign (the earlier square Newton and shooting formulations
    failed this way). A spline with fewer coefficients than tip samples has no such spurious
    solution, and it leaves the problem well conditioned.

    Parameters
    ----------
    arm : Arm
    path : TipPath
        Desired rest-to-rest tip motion.
    dt : float
        Torque hold period and tip sample spacing, s (use the controller period).
    tol : float
        Relative size of the neglected pre/post-actuation tails; sets ``t_pre`` (``t_post``)
        from the slowest unstable (stable) zero at the start (end) configuration.
    elbow : {"positive", "negative"}
    knot_spacing : float
        Knot spacing of the torque spline, s (a few ``dt``).
    segment : float
        Shooting segment length, s.
    max_iter : int
        Iteration limit.
    tip_tol : float
        Largest accepted tip error of the plan on the model, m.
    defect_tol : float
        Largest accepted mismatch where shooting segments join (rad, m, rad/s, m/s).
    smoothing : float
        Weight of the torque spline's second differences, m / (N m).
    constraint_weight : float
        Weight of the joints and boundary conditions relative to tip errors in m.
    end_rest : float
        Relative weight of the rest condition on the final state (0: only the unstable modes).
    substeps : int, optional
        RK4 steps per hold period (default: enough for the fastest vibration mode, ``|lambda| h
        <= 0.6``).
    max_prepost : float
        Upper bound of the pre/post intervals, s.
    initial : FeedforwardPlan, optional
        A linear plan used as initial guess (default :func:`plan_linear`).

    Returns
    -------
    FeedforwardPlan
        ``method="inversion"``; ``iterations``; ``residual`` (largest tip error on the model at
        the samples, m); ``info["residual_history"]`` (largest tip error after each
        iteration) and ``info["defect_history"]``. ``success`` is False, with ``status``
        ``"not-converged"`` (iteration limit), ``"stalled"`` or ``"diverged"``, when the
        tolerances are not met.

    Raises
    ------
    InputError
        Before any solve if the path leaves the workspace, comes near a singularity or leaves
        the joint ranges; after the solve if the planned torques exceed the arm's limits (naming
        the move time).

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
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu, spsolve

    from flexcontrol.linear.system import linearize_matrices

    started = time.perf_counter()
    _check_path(arm, path, elbow, dt)
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0 < tol < 1:
        raise InputError("tol", tol, "must lie in (0, 1)")
    if isinstance(end_rest, bool) or not isinstance(end_rest, (int, float)) or not end_rest >= 0:
        raise InputError("end_rest", end_rest, "must be >= 0")
    for name, val in (("knot_spacing", knot_spacing), ("segment", segment), ("tip_tol", tip_tol),
                      ("defect_tol", defect_tol), ("constraint_weight", constraint_weight),
                      ("max_prepost", max_prepost)):
        _positive_number(name, val)
    if isinstance(smoothing, bool) or not isinstance(smoothing, (int, float)) or not smoothing >= 0:
        raise InputError("smoothing", smoothing, "must be >= 0 in m/(N m)")
    for name, val in (("max_iter", max_iter), ("substeps", 1 if substeps is None else substeps)):
        if isinstance(val, bool) or not isinstance(val, int) or val < 1:
            raise InputError(name, val, "must be an integer >= 1")
    nq, nx = arm.nq, 2 * arm.nq
    T = path.duration
    th_ends = rigid_joint_path(arm.lengths, path, [0.0, T], elbow=elbow)[0]
    Ls, z_start = _boundary_rows(arm, th_ends[0], "unstable")
    Le, z_end = _boundary_rows(arm, th_ends[1], "stable")
    L = max(1, int(round(segment / dt)))
    t_pre = math.ceil(_tail_time(z_start, "unstable", tol, max_prepost) / dt) * dt
    n_move = int(math.ceil((t_pre + T + _tail_time(z_end, "stable", tol, max_prepost)) / dt - 1e-9))
    n_steps = int(math.ceil(n_move / L)) * L  # whole segments
    t = np.arange(n_steps + 1) * dt
    t_post = float(t[-1] - t_pre - T)
    n = len(t)
    M = n_steps // L
    p, v, _ = path.evaluate(t - t_pre)
    xs, xe = _rest_state(arm, th_ends[0]), _rest_state(arm, th_ends[1])
    lm0 = linearize_matrices(arm, theta=tuple(th_ends[0]), outputs=("tip",))
    start_rows = np.vstack([Ls, lm0.C @ lm0.A])  # excluded modes and tip velocity, at rest
    if substeps is None:  # RK4 accurate to ~1e-6 per step on the fastest vibration mode
        substeps = max(1, int(math.ceil(np.max(np.abs(np.linalg.eigvals(lm0.A))) * dt / 0.6)))
    end_rows = np.vstack([Le, np.eye(nx) * end_rest]) if end_rest > 0 else Le

    # initial guess: deflections and torques of the linear stable inversion, joints on the path
    lin = initial or plan_linear(arm, path, dt=dt, tol=tol, elbow=elbow)
    shift = t - (t_pre - lin.t_pre)
    X_lin = lin.reference(shift)
    th_path = rigid_joint_path(arm.lengths, path, t - t_pre, elbow=elbow)[0]
    q_g, qd_g = _consistent_guess(arm, p, v, X_lin[:, 2:nq], X_lin[:, nq + 2:], th_path)
    Bm = _spline_basis(t[:-1] + 0.5 * dt, float(t[-1]), knot_spacing)  # (n - 1, nc)
    nc = Bm.shape[1]
    U_lin = lin.feedforward(np.clip(shift[:-1], 0.0, lin.t[-1]))
    C_g = spsolve((Bm.T @ Bm + 1e-12 * sp.eye(nc)).tocsc(), Bm.T @ U_lin)
    nodes = np.arange(M + 1) * L
    ncx = nx * (M + 1)
    w = np.concatenate([np.hstack([q_g, qd_g])[nodes].ravel(), np.asarray(C_g).ravel()])

    step_fn, jac_fn, tip_fn = _step_functions(arm, dt, substeps)
    roll = step_fn.mapaccum(L).map(M)
    jac_n = jac_fn.map(n - 1)
    tip_n = tip_fn.map(n)

    # sparsity: each segment sees its start node and the spline coefficients it spans
    Bd = Bm.toarray()
    sup = [np.flatnonzero(np.any(Bd[s * L:(s + 1) * L] != 0, axis=0)) for s in range(M)]
    P = max(len(a) for a in sup)
    sup_idx = np.array([np.pad(a, (0, P - len(a)), mode="edge") for a in sup])  # (M, P)
    sup_mask = np.array([np.arange(P) < len(a) for a in sup], dtype=float)
    Bsup = np.stack([Bd[s * L:(s + 1) * L][:, sup_idx[s]] * sup_mask[s] for s in range(M)])  # (M, L, P)
    Wd = nx + 2 * P
    seg_cols = np.hstack([np.arange(M)[:, None] * nx + np.arange(nx), ncx + (2 * sup_idx[:, :, None] + np.arange(2)).reshape(M, -1)])
    r_tip = 2 * nodes[:-1, None] + 2 * (np.arange(L)[None, :] + 1)  # (M, L): first row of tip sample
    ns = start_rows.shape[0]
    r_start = 2 * n
    r_con = r_start + ns
    r_end = r_con + M * nx
    r_reg = r_end + end_rows.shape[0]
    D2 = sp.kron(sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(max(nc - 2, 0), nc)), sp.eye(2)).tocoo()
    reg = math.sqrt(smoothing)
    n_rows = r_reg + D2.shape[0]
    w_con = float(constraint_weight)

    def grid(r0, cols, nr):
        rr = np.broadcast_to(r0[..., None, None] + np.arange(nr)[:, None], r0.shape + (nr, cols.shape[-1]))
        cc = np.broadcast_to(cols[..., None, :], r0.shape + (nr, cols.shape[-1]))
        return rr.ravel(), cc.ravel()

    rr_tip, cc_tip = grid(r_tip, np.repeat(seg_cols[:, None, :], L, axis=1), 2)
    rr_con, cc_con = grid(r_con + np.arange(M) * nx, seg_cols, nx)
    rr_nxt, cc_nxt = grid(r_con + np.arange(M) * nx, (np.arange(1, M + 1)[:, None] * nx + np.arange(nx)), nx)
    rr_t0, cc_t0 = grid(np.array(0), np.arange(nq), 2)
    rr_s, cc_s = grid(np.array(r_start), np.arange(nx), ns)
    rr_e, cc_e = grid(np.array(r_end), M * nx + np.arange(nx), end_rows.shape[0])
    rows_all = np.concatenate([rr_t0, rr_tip, rr_s, rr_con, rr_nxt, rr_e, r_reg + D2.row])
    cols_all = np.concatenate([cc_t0, cc_tip, cc_s, cc_con, cc_nxt, cc_e, ncx + D2.col])
    v_nxt = np.broadcast_to(-w_con * np.eye(nx), (M, nx, nx)).ravel()
    v_s, v_e, v_reg = (w_con * start_rows).ravel(), (w_con * end_rows).ravel(), reg * D2.data

    def evaluate(w_):
        Xn = w_[:ncx].reshape(M + 1, nx)
        C = w_[ncx:].reshape(nc, 2)
        U = Bm @ C
        X = np.empty((n, nx))
        X[0] = Xn[0]
        X[1:] = np.asarray(roll(Xn[:-1].T, U.T)).T
        tip, Jt = tip_n(X[:, :nq].T)
        e_tip = np.asarray(tip).T - p
        defect = X[nodes[1:]] - Xn[1:]
        r = np.concatenate([e_tip.ravel(), w_con * (start_rows @ (Xn[0] - xs)), w_con * defect.ravel(),
                            w_con * (end_rows @ (Xn[-1] - xe)), reg * (D2 @ C.ravel())])
        return r, e_tip, defect, (Xn, U, X, Jt)

    def jacobian(state):
        Xn, U, X, Jt = state
        A, Bu = jac_n(X[:-1].T, U.T)
        A = np.asarray(A).reshape(nx, M, L, nx).transpose(1, 2, 0, 3)  # (M, L, nx, nx)
        Bu = np.asarray(Bu).reshape(nx, M, L, 2).transpose(1, 2, 0, 3)
        Jt = np.asarray(Jt).reshape(2, n, nq).transpose(1, 0, 2)
        S = np.zeros((M, nx, Wd))
        S[:, :, :nx] = np.eye(nx)
        v_tip = np.empty((M, L, 2, Wd))
        for j in range(L):
            S = A[:, j] @ S
            S[:, :, nx:] += (Bu[:, j][:, :, None, :] * Bsup[:, j][:, None, :, None]).reshape(M, nx, 2 * P)
            v_tip[:, j] = Jt[nodes[:-1] + j + 1] @ S[:, :nq]
        vals = np.concatenate([Jt[0].ravel(), v_tip.ravel(), v_s, (w_con * S).ravel(), v_nxt, v_e, v_reg])
        return sp.csr_matrix((vals, (rows_all, cols_all)), shape=(n_rows, len(w_)))

    w_ = w
    r, e_tip, defect, state = evaluate(w_)
    cost = 0.5 * float(r @ r)
    history = [float(np.max(np.abs(e_tip)))]
    dhistory = [float(np.max(np.abs(defect)))]
    mu, status, it = 1e-8, "not-converged", 0
    while True:
        done = history[-1] <= tip_tol and dhistory[-1] <= defect_tol
        if done and it > 0:
            status = "converged"
            break
        if not np.isfinite(cost):
            status = "diverged"
            break
        if it >= max_iter:
            break
        it += 1
        J = jacobian(state)
        H = (J.T @ J).tocsc()
        g = J.T @ r
        dH = sp.diags(H.diagonal() + 1e-30)
        improved = False
        for _ in range(10):
            try:
                step = splu((H + mu * dH).tocsc()).solve(-g)
            except RuntimeError:
                mu *= 10
                continue
            r2, e2, d2, state2 = evaluate(w_ + step)
            cost2 = 0.5 * float(r2 @ r2)
            if np.isfinite(cost2) and cost2 < cost:
                improved = True
                break
            mu *= 10
        if not improved:
            status = "stalled"
            break
        w_, r, e_tip, defect, state, cost = w_ + step, r2, e2, d2, state2, cost2
        mu = max(mu / 10, 1e-12)
        history.append(float(np.max(np.abs(e_tip))))
        dhistory.append(float(np.max(np.abs(defect))))
    Xn, U, X, _ = state
    tip_res, defect_max = history[-1], dhistory[-1]
    end_bc = float(np.max(np.abs(Le @ (Xn[-1] - xe))))
    ok = status == "converged" and bool(np.all(np.isfinite(X)))
    u_ff = np.vstack([U, np.zeros((1, 2))])
    if ok:
        _check_torque(arm, t, u_ff, t_pre)
        msg = (f"converged in {it} iterations: largest tip error {tip_res:.1e} m on the model, segment "
               f"mismatch {defect_max:.1e}, end-condition residual {end_bc:.1e}")
    else:
        X, u_ff = np.nan_to_num(X), np.nan_to_num(u_ff)
        msg = (f"{status} after {it} iterations (limit {max_iter}): largest tip error {tip_res:.2e} m "
               f"(tolerance {tip_tol:g} m), segment mismatch {defect_max:.2e} (tolerance {defect_tol:g})")
    info = {"zeros_start": [[float(c.real), float(c.imag)] for c in z_start],
            "zeros_end": [[float(c.real), float(c.imag)] for c in z_end],
            "dt": dt, "tol": tol, "elbow": elbow, "knot_spacing": knot_spacing, "segment": L * dt,
            "substeps": substeps, "smoothing": smoothing, "tip_tol": tip_tol, "defect_tol": defect_tol,
            "residual_history": history, "defect_history": dhistory, "end_condition_residual": end_bc}
    return FeedforwardPlan(t=t, u_ff=u_ff, x_ref=X, tip_ref=p, t_pre=t_pre, t_post=t_post, move_duration=T,
                           method="inversion", success=ok, status=status, message=msg, iterations=it,
                           residual=tip_res, solve_time=time.perf_counter() - started, info=info)


# ---------------------------------------------------------------------- baselines
def _rigid_inverse_dynamics(arm, th, thd, thdd):
    n = len(th)
    q = np.zeros((n, arm.nq))
    qd = np.zeros((n, arm.nq))
    q[:, :2], qd[:, :2] = th, thd
    B = arm.mass_matrix(q)[:, :2, :2]
    h = arm.bias_forces(q, qd)[:, :2]
    return np.einsum("nij,nj->ni", B, thdd) + h


def computed_torque_plan(arm, path: TipPath, *, dt: float = 1e-3, elbow: str = "positive",
                         t_post: float = 0.0) -> FeedforwardPlan:
    """Rigid-arm computed torque: inverse dynamics along the rigid IK path, deflections at zero."""
    started = time.perf_counter()
    _check_path(arm, path, elbow, dt)
    t = _times(0.0, path.duration, t_post, dt)
    th, thd, thdd = rigid_joint_path(arm.lengths, path, t, elbow=elbow)
    u = _rigid_inverse_dynamics(arm, th, thd, thdd)
    _check_torque(arm, t, u, 0.0)
    x = np.zeros((len(t), 2 * arm.nq))
    x[:, :2], x[:, arm.nq:arm.nq + 2] = th, thd
    return FeedforwardPlan(t=t, u_ff=u, x_ref=x, tip_ref=path.position(t), t_pre=0.0, t_post=t_post,
                           move_duration=path.duration, method="rigid-computed-torque",
                           message="rigid-arm inverse dynamics along the rigid inverse-kinematics path",
                           solve_time=time.perf_counter() - started, info={"dt": dt, "elbow": elbow})


def joint_pd_plan(arm, path: TipPath, *, dt: float = 1e-3, elbow: str = "positive", t_post: float = 0.0) -> FeedforwardPlan:
    """The rigid inverse-kinematics joint path with no feedforward (tracked by feedback alone)."""
    plan = computed_torque_plan(arm, path, dt=dt, elbow=elbow, t_post=t_post)
    return FeedforwardPlan(t=plan.t, u_ff=np.zeros_like(plan.u_ff), x_ref=plan.x_ref, tip_ref=plan.tip_ref,
                           t_pre=0.0, t_post=t_post, move_duration=plan.move_duration, method="joint-pd",
                           message="joint-space tracking of the rigid inverse-kinematics path",
                           solve_time=plan.solve_time, info=plan.info)


# ---------------------------------------------------------------------- evaluation
def feedback_gain(arm, plan: FeedforwardPlan, controller: str = "lqr") -> np.ndarray:
    """A tracking gain for ``plan``: the discrete LQR (``"lqr"``) or joint PD (``"pd"``) design
    at the rigid configuration in the middle of the move, at the plan's sample rate.

    Returns
    -------
    ndarray, shape (2, 2 nq)
        Gain on ``x - x_ref``.
    """
    from flexcontrol.design.laws import design_lqr, design_pd

    k = int(np.argmin(np.abs(plan.t - (plan.t_pre + 0.5 * plan.move_duration))))
    theta = tuple(float(v) for v in plan.x_ref[k, :2])
    rate = 1.0 / plan.dt
    if controller == "lqr":
        return np.asarray(design_lqr(arm, theta_ref=theta, discrete=True, rate=rate).gain)
    if controller == "pd":
        return np.asarray(design_pd(arm, theta_ref=theta, rate=rate).gain)
    raise InputError("controller", controller, "must be 'lqr' or 'pd'")


def track_plan(arm, plan: FeedforwardPlan, gain, *, settle: float = 0.5):
    """Simulate ``plan`` on the nonlinear arm with feedback ``u = u_ff - K (x - x_ref)`` at the
    plan's rate, from the plan's initial coordinates at rest, for the plan plus ``settle`` s.

    Returns
    -------
    (Trajectory, dict)
        The trajectory and :func:`tracking_errors`.
    """
    from flexcontrol.sim.simulator import simulate

    if isinstance(settle, bool) or not isinstance(settle, (int, float)) or not math.isfinite(settle) or settle < 0:
        raise InputError("settle", settle, "must be a time >= 0 in s")
    tr = simulate(arm, plan.q0, duration=plan.duration + settle, controller=plan.tracker(gain),
                  rate=1.0 / plan.dt)
    return tr, tracking_errors(plan, tr)


def tracking_errors(plan: FeedforwardPlan, traj) -> dict:
    """Tip errors of a simulated trajectory against the plan's desired path.

    Returns
    -------
    dict
        ``tip_rms_move`` (RMS tip error during the move, m), ``tip_max_move`` (m),
        ``residual_vibration`` (largest tip error after the move, m), ``tip_max_before`` (largest
        tip error before the move starts, m).
    """
    t = np.asarray(traj.t) - plan.t_pre
    T = plan.move_duration
    err = np.linalg.norm(np.asarray(traj.tip) - np.stack([np.interp(t + plan.t_pre, plan.t, plan.tip_ref[:, i], )
                                                         for i in range(2)], axis=1), axis=1)
    move = (t >= 0) & (t <= T)
    after, before = t > T, t < 0
    return {"tip_rms_move": float(np.sqrt(np.mean(err[move] ** 2))), "tip_max_move": float(np.max(err[move])),
            "residual_vibration": float(np.max(err[after])) if np.any(after) else 0.0,
            "tip_max_before": float(np.max(err[before])) if np.any(before) else 0.0}


#: Planners by name (all take ``(arm, path, *, dt, elbow)``).
PLANNERS = {"inversion": plan_inversion, "linear-inversion": plan_linear,
            "rigid-computed-torque": computed_torque_plan, "joint-pd": joint_pd_plan}
