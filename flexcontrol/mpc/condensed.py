"""The condensed MPC QP on OSQP: torques (and slacks) only, for a fixed or a time-varying linearisation.

With the linearisation ``dx_(k+1) = A_k dx_k + B_k du_k + r_k`` along ``(xbar_k, ubar_k)`` the
predicted deviations are affine in the start deviation ``dx0`` and the torque deviations
``v = (du_0..du_(N-1))``::

    dX_k = Phi_k dx0 + G_k v + c_k,        k = 0..N

so the QP has the ``2 N`` torques (plus the slacks of soft bounds) as variables, a dense
Gauss-Newton Hessian ``H = sum_k G_k' Q_k G_k + G_N' P G_N + R + D' S D`` (+ a small
regularisation) and constraint rows: identity torque bounds, bidiagonal torque-rate rows and
the dense rows ``C G_k`` of the bounded outputs (joints, tip deflections, deflection rates).

The work is split as the real-time iteration needs it:

* :meth:`CondensedQP.set_model` (preparation): condense the linearisation, load ``H`` and the
  constraint matrix into OSQP (which factorises the KKT system there);
* :meth:`CondensedQP.prepare` (preparation): the parts of the linear term and the bounds that do
  not depend on the new state (references, previous torque);
* :meth:`CondensedQP.feedback` (feedback phase): add the terms linear in ``dx0`` (two
  matrix-vector products) and solve, warm-started from the shifted previous primal and dual.

The sparsity patterns are structural (all entries that can be non-zero for some
linearisation), so matrix updates never change them.
"""

from __future__ import annotations

import math

import numpy as np

from flexcontrol.mpc.problem import MPCProblem, OSQPSettings

__all__ = ["CondensedQP"]

_BIG = 1e30


class _MaskedCSC:
    """A CSC pattern from a boolean mask; values taken from dense arrays in CSC order."""

    def __init__(self, mask):
        import scipy.sparse as sp

        mask = np.asarray(mask, dtype=bool)
        cols, rows = np.nonzero(mask.T)       # column-major order: CSC data order
        self.rows, self.cols, self.shape = rows, cols, mask.shape
        indptr = np.zeros(mask.shape[1] + 1, dtype=np.int64)
        np.add.at(indptr, cols + 1, 1)
        self.indptr = np.cumsum(indptr)
        self._sp = sp

    def values(self, dense) -> np.ndarray:
        return np.ascontiguousarray(dense[self.rows, self.cols], dtype=float)

    def matrix(self, dense):
        return self._sp.csc_matrix((self.values(dense), self.rows.copy(), self.indptr.copy()), shape=self.shape)


class CondensedQP:
    """The condensed QP of one :class:`MPCProblem` on OSQP (set up once, updated per sample).

    Parameters
    ----------
    problem : MPCProblem
    settings : OSQPSettings
    extra_settings : dict, optional
        Further OSQP settings.
    regularisation : float
        Added to the Hessian's diagonal, relative to its largest diagonal entry (a regularised
        Gauss-Newton Hessian; it keeps the KKT factorisation well posed when the torque weight
        is small against the state weights).

    Attributes
    ----------
    nv, nvar, nrows : int
        Torque variables (2 N), all variables (with slacks), constraint rows.
    groups : list of (int, int)
        (first row, rows per stage) of each row group, for the shifted dual warm start.
    """

    def __init__(self, problem: MPCProblem, *, settings: OSQPSettings, extra_settings: dict | None = None,
                 regularisation: float = 1e-9):
        p = problem
        c = p.constraints
        N, nx, nu = p.horizon, p.nx, 2
        self.problem, self.N, self.nx, self.nu = p, N, nx, nu
        self.reg = float(regularisation)
        self.nv = nv = N * nu
        self.bounds = [(nm, *p.bound_limits(nm, lo, hi), soft, p.bound_matrix(nm))
                       for nm, lo, hi, soft in c.output_bounds()]
        self.slack_of = {}
        nvar = nv
        for nm, _, _, soft, C in self.bounds:
            if soft:
                self.slack_of[nm] = nvar
                nvar += C.shape[0] * N
        self.nvar, self.ns = nvar, nvar - nv
        self.umax = None if c.torque is None else np.asarray(c.torque, float)
        self.dmax = None if c.torque_rate is None else np.asarray(c.torque_rate, float) * p.dt
        self.W = p.cost_weight
        self.R = p.weights.torque * p.dt
        self.S = p.weights.torque_rate / p.dt
        self.D = np.eye(nv) - np.eye(nv, k=-nu)       # (D U)_k = u_k - u_(k-1)
        Rb, Sb = np.kron(np.eye(N), self.R), np.kron(np.eye(N), self.S)
        self.Hu = Rb + self.D.T @ Sb @ self.D
        self.Fu, self.Fd = 2 * Rb, 2 * self.D.T @ Sb
        self._layout_rows()
        self.q_slack = np.full(self.ns, c.penalty)
        self.settings = settings
        self._opts = dict(settings.as_dict(), **(extra_settings or {}))
        self.setup_count = 0
        self._loaded = False
        self._make_solver()

    def _make_solver(self):
        import osqp

        self.solver = osqp.OSQP()
        self._osqp = osqp

    # ------------------------------------------------------------------ layout
    def _layout_rows(self):
        N, nu, nv, nvar = self.N, self.nu, self.nv, self.nvar
        # the outputs of stage k + 1 depend on v_j, j <= k
        dep = np.repeat(np.tril(np.ones((N, N), bool)), nu, axis=1)                    # (N, nv)
        masks, self.groups, self.row_of = [], [], {}
        rows = 0

        def add(mask, per_stage, name):
            nonlocal rows
            self.groups.append((rows, per_stage))
            self.row_of[name] = rows
            masks.append(mask)
            rows += mask.shape[0]

        pad = np.zeros((nv, nvar - nv), bool)
        if self.umax is not None:
            add(np.hstack([np.eye(nv, dtype=bool), pad]), nu, "torque")
        if self.dmax is not None:
            add(np.hstack([self.D != 0, pad]), nu, "torque_rate")
        for nm, _, _, soft, C in self.bounds:
            m = C.shape[0]
            if soft:  # per stage: c + s >= lo (m rows), c - s <= hi (m rows)
                M = np.zeros((N, 2 * m, nvar), bool)
                M[:, :, :nv] = dep[:, None, :]
                i_s = self.slack_of[nm]
                Is = np.eye(m * N, dtype=bool).reshape(N, m, m * N)
                M[:, :m, i_s:i_s + m * N] = Is
                M[:, m:, i_s:i_s + m * N] = Is
                add(M.reshape(2 * m * N, nvar), 2 * m, nm)
            else:
                add(np.hstack([np.repeat(dep, m, axis=0), np.zeros((m * N, nvar - nv), bool)]), m, nm)
        if self.ns:
            add(np.hstack([np.zeros((self.ns, nv), bool), np.eye(self.ns, dtype=bool)]), 0, "slack")
        self.nrows = rows
        self.Apat = _MaskedCSC(np.vstack(masks) if masks else np.zeros((0, nvar), bool))
        hmask = np.zeros((nvar, nvar), bool)
        hmask[:nv, :nv] = np.triu(np.ones((nv, nv), bool))
        hmask[np.arange(nv, nvar), np.arange(nv, nvar)] = True
        self.Hpat = _MaskedCSC(hmask)
        self.Lx = np.zeros((rows, self.nx))          # bounds shift: -Lx dx0

    # ------------------------------------------------------------------ preparation
    def set_model(self, A, B, Cz, xbar, ubar, zbar, r=None) -> None:
        """Condense the linearisation along ``(xbar (N+1, nx), ubar (N, nu))`` and load it.

        ``A`` (N, nx, nx), ``B`` (N, nx, nu), ``Cz`` (N, nz, nx) and ``zbar`` (N, nz): dynamics
        and cost-output Jacobians and values at the stages; ``r`` (N, nx): one-step defects.
        """
        p, N, nx, nv = self.problem, self.N, self.nx, self.nv
        Phi = np.empty((N + 1, nx, nx))
        G = np.zeros((N + 1, nx, nv))
        cv = np.zeros((N + 1, nx))
        Phi[0] = np.eye(nx)
        for k in range(N):
            Phi[k + 1] = A[k] @ Phi[k]
            G[k + 1, :, :2 * k] = A[k] @ G[k, :, :2 * k]
            G[k + 1, :, 2 * k:2 * k + 2] = B[k]
            cv[k + 1] = A[k] @ cv[k] + (0.0 if r is None else r[k])
        Cz = np.asarray(Cz)[1:]
        CzW = p.dt * (Cz.transpose(0, 2, 1) @ self.W)                          # (N-1, nx, nz)
        QG = (CzW @ Cz) @ G[1:N]                                               # stage weights times G
        GN = G[N]
        PG = p.terminal @ GN
        # sums of per-stage products: small GEMMs that OpenBLAS runs on one thread (one large GEMM
        # is split over threads, which costs milliseconds when the cores are busy)
        H = np.matmul(G[1:N].transpose(0, 2, 1), QG).sum(axis=0) + GN.T @ PG + self.Hu
        H = 0.5 * (H + H.T)
        H[np.diag_indices(nv)] += self.reg * max(1.0, float(np.max(np.diag(H))))
        self.H = H      # the cost is v' H v + q' v (the solvers get 2 H)
        self.Fx = 2 * (np.matmul(QG.transpose(0, 2, 1), Phi[1:N]).sum(axis=0) + PG.T @ Phi[N])
        Fz = 2 * (G[1:N].transpose(0, 2, 1) @ CzW)                             # (N-1, nv, nz)
        self.Fz2 = Fz.transpose(1, 0, 2).reshape(nv, -1)
        self.FN = 2 * PG.T
        self.zc = (Cz @ cv[1:N, :, None])[:, :, 0] + zbar[1:]                   # z at v = 0, dx0 = 0
        self.xN = cv[N] + xbar[N]
        self.Phi, self.G, self.cv = Phi, G, cv
        self.xbar, self.ubar = np.asarray(xbar, float), np.asarray(ubar, float)
        Hfull = np.zeros((self.nvar, self.nvar))
        Hfull[:nv, :nv] = 2 * H
        if self.ns:
            Hfull[np.arange(nv, self.nvar), np.arange(nv, self.nvar)] = 2 * p.constraints.penalty_quadratic
        Amat = self._constraint_matrix(G)
        self._load(Hfull, Amat)

    def _constraint_matrix(self, G):
        N, nv, nvar = self.N, self.nv, self.nvar
        Amat = np.zeros((self.nrows, nvar))
        if self.umax is not None:
            r0 = self.row_of["torque"]
            Amat[r0:r0 + nv, :nv] = np.eye(nv)
        if self.dmax is not None:
            r0 = self.row_of["torque_rate"]
            Amat[r0:r0 + nv, :nv] = self.D
        for nm, _, _, soft, C in self.bounds:
            r0, m = self.row_of[nm], C.shape[0]
            CG = C @ G[1:]                                         # (N, m, nv)
            CPhi = C @ self.Phi[1:]                                # (N, m, nx)
            if soft:
                blk = Amat[r0:r0 + 2 * m * N].reshape(N, 2 * m, nvar)
                blk[:, :m, :nv] = CG
                blk[:, m:, :nv] = CG
                i_s = self.slack_of[nm]
                Is = np.eye(m * N).reshape(N, m, m * N)
                blk[:, :m, i_s:i_s + m * N] = Is
                blk[:, m:, i_s:i_s + m * N] = -Is
                Lb = self.Lx[r0:r0 + 2 * m * N].reshape(N, 2 * m, self.nx)
                Lb[:, :m] = CPhi
                Lb[:, m:] = CPhi
            else:
                Amat[r0:r0 + m * N, :nv] = CG.reshape(m * N, nv)
                self.Lx[r0:r0 + m * N] = CPhi.reshape(m * N, self.nx)
        if self.ns:
            r0 = self.row_of["slack"]
            Amat[r0:r0 + self.ns, nv:] = np.eye(self.ns)
        return Amat

    def _load(self, Hfull, Amat):
        if not self._loaded:
            self._H0, self._A0 = Hfull, Amat
            return
        self.solver.update(Px=self.Hpat.values(Hfull), Ax=self.Apat.values(Amat))

    def prepare(self, u_prev, zref, xref, uref) -> None:
        """The state-independent linear term and bounds for references from the next sample.

        ``zref`` (N, nz) cost-output references of stages 0..N-1, ``xref`` (N + 1, nx),
        ``uref`` (N, nu), ``u_prev`` (nu,) the torque applied before the first stage.
        """
        N, nv = self.N, self.nv
        ubar = self.ubar
        d0 = np.diff(np.vstack([np.asarray(u_prev, float)[None], ubar]), axis=0).ravel()
        ez = self.zc - zref[1:N]
        q = np.empty(self.nvar)
        q[:nv] = (self.Fz2 @ ez.ravel() + self.FN @ (self.xN - xref[N])
                  + self.Fu @ (ubar - uref).ravel() + self.Fd @ d0)
        q[nv:] = self.q_slack
        lo = np.empty(self.nrows)
        hi = np.empty(self.nrows)
        if self.umax is not None:
            r0 = self.row_of["torque"]
            lo[r0:r0 + nv] = (-self.umax[None] - ubar).ravel()
            hi[r0:r0 + nv] = (self.umax[None] - ubar).ravel()
        if self.dmax is not None:
            r0 = self.row_of["torque_rate"]
            lo[r0:r0 + nv] = np.tile(-self.dmax, N) - d0
            hi[r0:r0 + nv] = np.tile(self.dmax, N) - d0
        Xf = self.xbar[1:] + self.cv[1:]                 # predicted states at v = 0, dx0 = 0
        for nm, blo, bhi, soft, C in self.bounds:
            r0, m = self.row_of[nm], C.shape[0]
            v0 = Xf @ C.T
            if soft:
                lb = np.full((N, 2 * m), -math.inf)
                ub = np.full((N, 2 * m), math.inf)
                lb[:, :m] = blo[None] - v0
                ub[:, m:] = bhi[None] - v0
                lo[r0:r0 + 2 * m * N], hi[r0:r0 + 2 * m * N] = lb.ravel(), ub.ravel()
            else:
                lo[r0:r0 + m * N] = (blo[None] - v0).ravel()
                hi[r0:r0 + m * N] = (bhi[None] - v0).ravel()
        if self.ns:
            r0 = self.row_of["slack"]
            lo[r0:], hi[r0:] = 0.0, math.inf
        self._q0, self._lo0, self._hi0 = q, np.clip(lo, -_BIG, _BIG), np.clip(hi, -_BIG, _BIG)

    # ------------------------------------------------------------------ feedback
    def feedback(self, dx0, warm_x=None, warm_y=None):
        """Solve the prepared QP for the start deviation ``dx0``; returns OSQP's result."""
        q = self._q0.copy()
        q[:self.nv] += self.Fx @ dx0
        shift = self.Lx @ dx0
        lo, hi = self._lo0 - shift, self._hi0 - shift
        if not self._loaded:
            self.solver.setup(self.Hpat.matrix(self._H0), q, self.Apat.matrix(self._A0), lo, hi,
                              verbose=False, warm_starting=True, **self._opts)
            self._loaded = True
            self.setup_count += 1
        else:
            self.solver.update(q=q, l=lo, u=hi)
        if warm_x is not None:
            self.solver.warm_start(x=warm_x, y=warm_y)
        return self.solver.solve(raise_error=False)

    def restart(self) -> None:
        """Make the next solve start as a fresh QP's first does: from the zero iterate, with the
        settings' step size ``rho`` (OSQP keeps its last iterate and adapts ``rho`` from solve to
        solve). The matrices and their factorisation are kept."""
        if self.setup_count:
            self.solver.update_settings(rho=float(self.settings.rho))
            self.solver.warm_start(x=np.zeros(self.nvar), y=np.zeros(self.nrows))

    def accepted(self, res) -> bool:
        S = self._osqp.SolverStatus
        return res.info.status_val in (S.OSQP_SOLVED, S.OSQP_SOLVED_INACCURATE) and bool(np.all(np.isfinite(res.x)))

    def split(self, z, dx0):
        """QP solution -> predicted states (N + 1, nx) and torques (N, nu) (absolute)."""
        v = z[:self.nv]
        dX = np.einsum("kij,j->ki", self.Phi, dx0) + self.G @ v + self.cv
        return self.xbar + dX, self.ubar + v.reshape(self.N, self.nu)

    def shift(self, z, y, s):
        """Primal (torque deviations zero: the linearisation is the shifted plan) and dual moved ``s`` samples."""
        N = self.N
        idx = np.minimum(np.arange(s, s + N), N - 1)
        zs = np.zeros(self.nvar)
        for nm, _, _, _soft, C in self.bounds:
            if nm in self.slack_of:
                i_s, m = self.slack_of[nm], C.shape[0]
                zs[i_s:i_s + m * N] = z[i_s:i_s + m * N].reshape(N, m)[idx].ravel()
        ys = y.copy()
        for r0, m in self.groups:
            if m:
                ys[r0:r0 + N * m] = y[r0:r0 + N * m].reshape(N, m)[idx].ravel()
        if self.ns:  # slack rows: in the slack order
            r0 = self.row_of["slack"]
            ys[r0:] = self._shift_slacks(y[r0:], idx)
        return zs, ys

    def _shift_slacks(self, v, idx):
        out, j, N = np.empty_like(v), 0, self.N
        for _, _, _, soft, C in self.bounds:
            if soft:
                m = C.shape[0]
                out[j:j + m * N] = v[j:j + m * N].reshape(N, m)[idx].ravel()
                j += m * N
        return out

    def shift_fixed(self, z, y, s):
        """Primal and dual moved ``s`` samples for a fixed linearisation (torques shifted too)."""
        zs, ys = self.shift(z, y, s)
        N = self.N
        idx = np.minimum(np.arange(s, s + N), N - 1)
        zs[:self.nv] = z[:self.nv].reshape(N, self.nu)[idx].ravel()
        return zs, ys
