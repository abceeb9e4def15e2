"""Linear stable inversion of the tip output (Devasia, Chen & Paden 1996).

About one configuration, in normal form the tip chain ``xi = (y, y')`` is prescribed and the zero
dynamics ``eta' = A_eta eta + A_xi xi_d(t)`` (eigenvalues = the transmission zeros) are split into
modes: stable ones are integrated forward from rest, unstable ones backward from rest at the end
(exact exponential integration, forcing linear between samples). The slowest unstable (stable)
zero sets the pre- (post-) actuation time for a tolerance: ``T = ln(1 / tol) / min |Re z|``.

The same normal form gives the boundary conditions and the pre/post-actuation times of the
nonlinear inversion (:mod:`flexcontrol.planning.inversion`).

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

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.planning._checks import check_path, check_torque, plan_times
from flexcontrol.planning.paths import TipPath, rigid_joint_path
from flexcontrol.planning.plan import FeedforwardPlan

__all__ = ["zero_dynamics", "plan_linear", "boundary_rows", "tail_time"]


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


def _stable_eta(A_eta, g, dt):
    """Bounded solution of ``eta' = A_eta eta + g(t)``: unstable modes backward from rest at the
    end, stable and centre modes forward from rest at the start."""
    lam, V = np.linalg.eig(A_eta)
    scale = np.max(np.abs(lam))
    gm = g @ np.linalg.inv(V).T  # modal forcing (n, m)
    zeta = np.empty_like(gm)
    for i, li in enumerate(lam):
        if li.real > 1e-6 * scale:  # unstable: backward from rest at the end
            zb = _exp_integrate(-li, -gm[::-1, i], dt, -gm[-1, i] / li)
            zeta[:, i] = zb[::-1]
        else:  # stable and centre modes: forward from rest at the start
            z0 = -gm[0, i] / li if abs(li) > 1e-12 * scale else 0.0
            zeta[:, i] = _exp_integrate(li, gm[:, i], dt, z0)
    return (zeta @ V.T).real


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
    check_path(arm, path, elbow, dt)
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
    t = plan_times(t_pre, T, t_post, dt)
    p, v, a = path.evaluate(t - t_pre)
    y0 = lm.y
    xi = np.hstack([p - y0, v])  # (n, 4)
    g = xi @ zd["A_xi"].T  # (n, 8) forcing of eta
    eta = _stable_eta(zd["A_eta"], g, dt)
    dx = np.hstack([xi, eta]) @ zd["Ti"].T
    du = (a - dx @ (lm.C @ lm.A @ lm.A).T) @ zd["G"].T
    x_ref = lm.x + dx
    u_ff = lm.u + du
    tip_model = y0 + dx @ lm.C.T
    check_torque(arm.parameters.limits.torque, t, u_ff, t_pre)
    resid = float(np.max(np.abs(tip_model - p)))
    info = {"zeros": [[float(c.real), float(c.imag)] for c in z], "theta_linearisation": th_mid.tolist(),
            "tol": tol, "dt": dt, "elbow": elbow}
    if arm.parameters.gravity != (0.0, 0.0):    # held at the end of the move
        info["holding_torque_end"] = [float(v) for v in u_ff[-1]]
    return FeedforwardPlan(t=t, u_ff=u_ff, x_ref=x_ref, tip_ref=p, t_pre=t_pre, t_post=t_post, move_duration=T,
                           method="linear-inversion", success=True, status="converged",
                           message=f"linear stable inversion about theta = {np.round(th_mid, 4).tolist()} rad",
                           iterations=0, residual=resid, solve_time=time.perf_counter() - started, info=info)


def boundary_rows(arm, theta, keep: str):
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


def tail_time(zeros, side: str, tol: float, cap: float) -> float:
    """Time for the slowest hyperbolic zero on ``side`` to decay by ``tol``, s."""
    re = np.real(zeros)
    scale = np.max(np.abs(zeros))
    sel = re > 1e-6 * scale if side == "unstable" else re < -1e-6 * scale
    if not np.any(sel):
        return 0.0
    return min(cap, math.log(1.0 / tol) / float(np.min(np.abs(re[sel]))))
