"""The nonlinear stable inversion as a structured least-squares problem (multiple shooting).

Unknowns ``w = (X_0, ..., X_M, C)``: the states at the ``M + 1`` shooting nodes (``segment`` s
apart) and the coefficients ``C`` of a cubic-spline torque, held at its interval means on the
controller grid ``dt``. Residual blocks, each a set of rows of one sparse Jacobian:

=============  ===============================================================  ===============
block          rows                                                             weight
=============  ===============================================================  ===============
tip            tip position minus the path, every sample (m)                    1
start          the first node minus rest at the start configuration (the plan   ``w_con``
               starts from rest, as the arm does; the pre-actuation interval
               is long enough for the unstable zero-dynamics modes to have
               decayed to the tail tolerance backwards in time)
defects        end of each segment's RK4 rollout minus the next node             ``w_con``
end            unstable zero-dynamics modes at the last node; the whole state   ``w_con``
               at rest (weighted ``end_rest``)
smoothing      the torque's content above ``hf_cutoff`` Hz (rows of a factor   ``sqrt(smooth)``
               of the quadratic form of the discrete Fourier transform's
               high band): keeps the zero-dynamics ripple and the fast
               pre/post-actuation transients out of the torque
torque limit   ``max(0, |u_k| - u_max)``, every held sample (N m)               ``w_lim``
deflection     ``max(0, |w_i(q_k)| - w_max)``, each link's tip deflection,      ``w_lim``
               every sample (m)
timing rate    with retiming: ``max(0, min_rate - tau'(t_k))``, every sample    ``w_lim``
timing shift   with retiming: the shift coefficients ``c`` (s), a light          ``warp_weight``
               regularisation that keeps the timing law where it suffices
=============  ===============================================================  ===============

With retiming (:class:`flexcontrol.planning.retiming.TimeWarp`) the unknowns end with the
shift coefficients ``c`` and the tip rows compare with ``path(t + Delta(t; c))``; their
Jacobian columns are ``-path'(tau) b_j(t)``.

The limit rows are exact penalties of inequality constraints: they vanish inside the limits, and
a solution of the least-squares problem that meets the tip tolerance with them at zero solves
the constrained inversion. Their pattern is fixed, only their values change with the active set.

Why this formulation (kept from the first planner): exact tip constraints at every sample give
square systems that are numerically singular for this arm. ``C A B`` has one singular value
1e-5 of the other, so over one sample the tip responds to one torque direction as an output of
higher relative degree, the sampled inverse has zeros outside the unit circle and its
solutions alternate in sign. A smooth torque with fewer coefficients than tip samples has no
such spurious solution and the least-squares problem stays well conditioned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["ShootingProblem", "spline_basis"]


def spline_basis(t_mid, t_end: float, spacing: float):
    """Cubic B-spline design matrix (clamped, uniform knots about ``spacing`` s apart), sparse."""
    from scipy.interpolate import BSpline

    m = max(1, int(np.ceil(t_end / spacing)))
    knots = np.concatenate([[0.0] * 3, np.linspace(0.0, t_end, m + 1), [t_end] * 3])
    return BSpline.design_matrix(np.clip(t_mid, 0.0, t_end), knots, 3).tocsr()


_HF_CACHE: dict = {}


def high_pass_rows(Bm, dt: float, cutoff: float) -> np.ndarray:
    """Rows ``R`` with ``|R c|^2`` = the energy above ``cutoff`` Hz of the held torque ``Bm c``
    (its discrete Fourier transform over the plan), for one joint's spline coefficients ``c``;
    ``R`` is the Cholesky factor of the quadratic form (cached per grid)."""
    key = (Bm.shape, Bm.nnz, float(dt), float(cutoff), float(Bm.data.sum()))
    if key not in _HF_CACHE:
        B = Bm.toarray()
        F = np.fft.rfft(B, axis=0)
        f = np.fft.rfftfreq(B.shape[0], dt)
        F[f <= cutoff] = 0.0
        H = np.fft.irfft(F, n=B.shape[0], axis=0)
        G = H.T @ H
        G += 1e-12 * np.trace(G) / len(G) * np.eye(len(G))
        R = np.linalg.cholesky(G).T
        R[np.abs(R) < 1e-12 * np.max(np.abs(R))] = 0.0
        _HF_CACHE.clear()
        _HF_CACHE[key] = R
    return _HF_CACHE[key]


def _grid(r0, cols, nr):
    """Row and column indices of dense blocks of ``nr`` rows starting at ``r0`` over ``cols``."""
    rr = np.broadcast_to(r0[..., None, None] + np.arange(nr)[:, None], r0.shape + (nr, cols.shape[-1]))
    cc = np.broadcast_to(cols[..., None, :], r0.shape + (nr, cols.shape[-1]))
    return rr.ravel(), cc.ravel()


@dataclass
class Evaluation:
    """Residual vector and the quantities the Jacobian and the reports need."""

    r: np.ndarray
    tip_error: float
    defect: float
    torque_excess: float
    deflection_excess: float
    X: np.ndarray
    U: np.ndarray
    stages: np.ndarray
    Jt: np.ndarray
    w: np.ndarray
    defl: np.ndarray
    p: np.ndarray = None
    v: np.ndarray = None
    shift: np.ndarray = None
    rate_excess: float = 0.0

    @property
    def cost(self) -> float:
        return 0.5 * float(np.sum(self.r * self.r))


class ShootingProblem:
    """Residuals and exact sparse Jacobian of the inversion (see the module docstring).

    Parameters
    ----------
    dm : DiscreteModel
        Held-torque steps of the arm.
    p : ndarray (n, 2)
        Desired tip at the samples, m.
    L : int
        Samples per shooting segment (``n - 1`` is a multiple of it).
    Bm : sparse (n - 1, nc)
        Torque spline basis at the hold intervals.
    xs, xe : ndarray (nx,)
        Rest states at the start and the end.
    start_rows, end_rows : ndarray
        Boundary rows on ``X_0 - xs`` and ``X_M - xe``.
    phi : ndarray (nq - 2, 2)
        Tip deflection of each link as a linear function of the deflection coordinates.
    torque_limit : (2,) or None
        N m.
    deflection_limit : (2,)
        Largest tip deflection of each link, m.
    w_con, smooth, w_lim : float
        Weights (see the module docstring).
    hf_cutoff : float
        Lowest penalised torque frequency, Hz.
    warp : TimeWarp, optional
        Retiming of the path (``p`` is then the reference at zero shift).
    warp_weight : float
        Weight of the shift coefficients, m/s (1e-2: a 10 ms shift costs as much as 0.1 mm of tip
        error at one sample, so the timing moves only where the tip needs it).
    """

    def __init__(self, dm, p, L, Bm, xs, xe, start_rows, end_rows, phi, torque_limit, deflection_limit,
                 w_con, smooth, w_lim, hf_cutoff=10.0, warp=None, warp_weight=1e-2):
        self.dm, self.p, self.L, self.Bm = dm, p, L, Bm.tocsr()
        self.warp, self.w_warp = warp, float(warp_weight)
        self.nw = 0 if warp is None else warp.n
        self.xs, self.xe, self.start_rows, self.end_rows, self.phi = xs, xe, start_rows, end_rows, phi
        self.umax = None if torque_limit is None else np.asarray(torque_limit, dtype=float)
        self.wmax = np.asarray(deflection_limit, dtype=float)
        self.w_con, self.reg, self.w_lim = float(w_con), float(np.sqrt(smooth)), float(w_lim)
        nq = self.nq = dm.nq
        nx = self.nx = 2 * nq
        self.n = n = len(p)
        self.M = M = (n - 1) // L
        self.nodes = np.arange(M + 1) * L
        self.nc = nc = Bm.shape[1]
        self.ncx = nx * (M + 1)
        self.n_var = self.ncx + 2 * nc + self.nw
        self.Hf = sp.kron(sp.csr_matrix(high_pass_rows(self.Bm, dm.dt, hf_cutoff)), sp.eye(2)).tocoo()
        self._pattern()

    # ------------------------------------------------------------------ structure
    def _pattern(self):
        nq, nx, n, M, L = self.nq, self.nx, self.n, self.M, self.L
        Bd = self.Bm.toarray()
        sup = [np.flatnonzero(np.any(Bd[s * L:(s + 1) * L] != 0, axis=0)) for s in range(M)]
        P = max(len(a) for a in sup)
        sup_idx = np.array([np.pad(a, (0, P - len(a)), mode="edge") for a in sup])
        mask = np.array([np.arange(P) < len(a) for a in sup], dtype=float)
        self.Bsup = np.stack([Bd[s * L:(s + 1) * L][:, sup_idx[s]] * mask[s] for s in range(M)])  # (M, L, P)
        self.P, self.Wd = P, nx + 2 * P
        seg_cols = np.hstack([np.arange(M)[:, None] * nx + np.arange(nx),
                              self.ncx + (2 * sup_idx[:, :, None] + np.arange(2)).reshape(M, -1)])
        r_tip = 2 * (self.nodes[:-1, None] + np.arange(L)[None, :] + 1)
        ns, ne = self.start_rows.shape[0], self.end_rows.shape[0]
        self.r_start = 2 * n
        self.r_con = self.r_start + ns
        self.r_end = self.r_con + M * nx
        self.r_reg = self.r_end + ne
        self.r_tq = self.r_reg + self.Hf.shape[0]
        self.r_df = self.r_tq + 2 * (n - 1)
        self.r_wp = self.r_df + 2 * (n - 1)
        self.r_wr = self.r_wp + (n if self.nw else 0)
        self.n_rows = self.r_wr + self.nw
        seg_rep = np.repeat(seg_cols[:, None, :], L, axis=1)
        Bc = self.Bm.tocoo()
        blocks = [_grid(np.array(0), np.arange(nq), 2), _grid(r_tip, seg_rep, 2),
                  _grid(np.array(self.r_start), np.arange(nx), ns),
                  _grid(self.r_con + np.arange(M) * nx, seg_cols, nx),
                  _grid(self.r_con + np.arange(M) * nx, np.arange(1, M + 1)[:, None] * nx + np.arange(nx), nx),
                  _grid(np.array(self.r_end), M * nx + np.arange(nx), ne),
                  (np.concatenate([self.r_tq + 2 * Bc.row, self.r_tq + 2 * Bc.row + 1]),
                   np.concatenate([self.ncx + 2 * Bc.col, self.ncx + 2 * Bc.col + 1])),
                  _grid(self.r_df - 2 + r_tip, seg_rep, 2)]
        if self.nw:
            cw = self.ncx + 2 * self.nc
            Wb, Wr = self.warp.basis.tocoo(), self.warp.rate_basis.tocoo()
            self._wb, self._wr = Wb, Wr
            blocks += [(np.concatenate([2 * Wb.row, 2 * Wb.row + 1]), cw + np.concatenate([Wb.col, Wb.col])),
                       (self.r_wp + Wr.row, cw + Wr.col),
                       (self.r_wr + np.arange(self.nw), cw + np.arange(self.nw))]
        self.rows = np.concatenate([b[0] for b in blocks])
        self.cols = np.concatenate([b[1] for b in blocks])
        self._bc = Bc
        self.constraint_rows = np.arange(self.r_start, self.r_reg)
        Hc = (self.reg ** 2) * (self.Hf.T @ self.Hf).tocoo()
        self.extra_hessian = sp.csr_matrix((Hc.data, (self.ncx + Hc.row, self.ncx + Hc.col)),
                                           shape=(self.n_var, self.n_var))

    # ------------------------------------------------------------------ evaluation
    def split(self, w):
        """Node states (M + 1, nx) and torque spline coefficients (nc, 2) of ``w``."""
        return w[:self.ncx].reshape(self.M + 1, self.nx), w[self.ncx:self.ncx + 2 * self.nc].reshape(self.nc, 2)

    def warp_coefficients(self, w) -> np.ndarray:
        """The retiming coefficients of ``w`` (empty without retiming)."""
        return w[self.ncx + 2 * self.nc:]

    def reference(self, w):
        """Tip reference at the samples (n, 2) m, its path velocity there (n, 2) m/s or None, and
        the time shift (n,) s, for the unknowns ``w``."""
        if not self.nw:
            return self.p, None, np.zeros(self.n)
        return self.warp.reference(self.warp_coefficients(w))

    def evaluate(self, w) -> Evaluation:
        """Residuals at ``w`` (non-finite entries if a rollout diverged)."""
        nq, nx, M, L = self.nq, self.nx, self.M, self.L
        Xn, C = self.split(w)
        U = self.Bm @ C
        with np.errstate(all="ignore"):
            Xs, S = self.dm.rollout(Xn[:-1], U.reshape(M, L, 2))
        X = np.vstack([Xn[:1], Xs[:, 1:].reshape(M * L, nx)])
        finite = bool(np.all(np.isfinite(X)))
        Xsafe = X if finite else np.nan_to_num(X, nan=0.0, posinf=0.0, neginf=0.0)
        tip, Jt = self.dm.tip(Xsafe[:, :nq])
        p_ref, v_ref, shift = self.reference(w)
        e_tip = tip - p_ref
        defect = Xs[:, -1] - Xn[1:]
        defl = Xsafe[:, 2:nq] @ self.phi
        d_ex = np.maximum(np.abs(defl[1:]) - self.wmax, 0.0)
        u_ex = np.zeros_like(U) if self.umax is None else np.maximum(np.abs(U) - self.umax, 0.0)
        wc = self.w_con
        r = np.concatenate([e_tip.ravel(), wc * (self.start_rows @ (Xn[0] - self.xs)), wc * defect.ravel(),
                            wc * (self.end_rows @ (Xn[-1] - self.xe)), self.reg * (self.Hf @ C.ravel()),
                            self.w_lim * u_ex.ravel(), self.w_lim * d_ex.ravel()])
        rate_ex = np.zeros(0)
        if self.nw:
            cw = self.warp_coefficients(w)
            rate_ex = np.maximum(self.warp.min_rate - self.warp.rate(cw), 0.0)
            r = np.concatenate([r, self.w_lim * rate_ex, self.w_warp * cw])
        if not finite:
            r = np.full_like(r, np.nan)
        return Evaluation(r=r, tip_error=float(np.max(np.abs(e_tip))), defect=float(np.max(np.abs(defect))),
                          torque_excess=float(np.max(u_ex)), deflection_excess=float(np.max(d_ex)),
                          X=X, U=U, stages=S, Jt=Jt, w=w, defl=defl, p=p_ref, v=v_ref, shift=shift,
                          rate_excess=float(np.max(rate_ex, initial=0.0)))

    def jacobian(self, ev: Evaluation):
        """Sparse Jacobian of the residuals at ``ev`` (exact sensitivities), without the rows of the
        constant high-pass block: their contribution to the normal equations is
        :attr:`extra_hessian` (its gradient ``extra_hessian @ w``)."""
        nq, nx, M, L, P = self.nq, self.nx, self.M, self.L, self.P
        A, Bu = self.dm.jacobians(ev.stages.reshape(M * L, -1, nx), ev.U)
        A, Bu = A.reshape(M, L, nx, nx), Bu.reshape(M, L, nx, 2)
        S = np.zeros((M, nx, self.Wd))
        S[:, :, :nx] = np.eye(nx)
        v_tip = np.empty((M, L, 2, self.Wd))
        v_df = np.empty((M, L, 2, self.Wd))
        sgn = np.sign(ev.defl[1:]) * (np.abs(ev.defl[1:]) > self.wmax)
        sgn = sgn.reshape(M, L, 2)
        for j in range(L):
            S = A[:, j] @ S
            S[:, :, nx:] += (Bu[:, j][:, :, None, :] * self.Bsup[:, j][:, None, :, None]).reshape(M, nx, 2 * P)
            v_tip[:, j] = ev.Jt[self.nodes[:-1] + j + 1] @ S[:, :nq]
            v_df[:, j] = sgn[:, j, :, None] * (self.phi.T @ S[:, 2:nq])
        if self.umax is None:
            v_tq = np.zeros(2 * self._bc.nnz)
        else:
            act = np.sign(ev.U) * (np.abs(ev.U) > self.umax)
            v_tq = self.w_lim * np.concatenate([act[self._bc.row, 0], act[self._bc.row, 1]]) * np.tile(self._bc.data, 2)
        wc = self.w_con
        vals = np.concatenate([ev.Jt[0].ravel(), v_tip.ravel(), (wc * self.start_rows).ravel(), (wc * S).ravel(),
                               np.broadcast_to(-wc * np.eye(nx), (M, nx, nx)).ravel(), (wc * self.end_rows).ravel(),
                               v_tq, self.w_lim * v_df.ravel()])
        if self.nw:
            Wb, Wr = self._wb, self._wr
            act = (self.warp.rate(self.warp_coefficients(ev.w)) < self.warp.min_rate).astype(float)
            vals = np.concatenate([vals, -ev.v[Wb.row, 0] * Wb.data, -ev.v[Wb.row, 1] * Wb.data,
                                   -self.w_lim * act[Wr.row] * Wr.data, np.full(self.nw, self.w_warp)])
        return sp.csr_matrix((vals, (self.rows, self.cols)), shape=(self.n_rows, self.n_var))
