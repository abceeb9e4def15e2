"""The sparse MPC QP on OSQP: states, torques and slacks as variables, fixed sparsity pattern.

All variables ``(dx_0..dx_N, du_0..du_(N-1), slacks)`` are kept, in deviations from a
linearisation trajectory (a fixed operating point or the reference of the linear time-varying
variant)::

    dx_0 = x - xbar_0,   dx_(k+1) = A_k dx_k + B_k du_k + r_k,   r_k = Phi(xbar_k, ubar_k) - xbar_(k+1)

The sparsity pattern is fixed when the controller is built; every sample only ``q, l, u`` (and,
for time-varying models, the values ``Px``, ``Ax``) are updated. States are scaled by the
Cholesky factor of the terminal weight (see :class:`StructuredQP`).
"""

from __future__ import annotations

import math

import numpy as np

from flexcontrol.mpc.problem import MPCProblem, OSQPSettings

__all__ = ["StructuredQP"]


# ---------------------------------------------------------------------- sparse pattern helper
class _Pattern:
    """Fixed sparsity pattern assembled from batches of equally shaped blocks.

    ``add(rows0, cols0, mask)`` registers ``mask``-shaped blocks at offsets ``(rows0[i],
    cols0[i])``; :meth:`values` maps per-batch block stacks to the CSC data order.
    """

    def __init__(self, shape, *, upper=False):
        self.shape = shape
        self.upper = upper
        self.batches = []
        self._r, self._c = [], []
        self.nnz = 0

    def add(self, rows0, cols0, mask):
        mask = np.asarray(mask, dtype=bool)
        ii, jj = np.nonzero(mask)
        rows0 = np.atleast_1d(np.asarray(rows0, dtype=int))
        cols0 = np.atleast_1d(np.asarray(cols0, dtype=int))
        r = (rows0[:, None] + ii[None, :]).ravel()
        c = (cols0[:, None] + jj[None, :]).ravel()
        if self.upper and np.any(r > c):
            raise RuntimeError("upper-triangular pattern got a lower entry")
        self._r.append(r)
        self._c.append(c)
        self.batches.append((mask, len(rows0)))
        self.nnz += r.size
        return len(self.batches) - 1

    def finalize(self):
        r = np.concatenate(self._r) if self._r else np.zeros(0, int)
        c = np.concatenate(self._c) if self._c else np.zeros(0, int)
        order = np.lexsort((r, c))  # CSC: by column, then row
        rc = np.stack([r[order], c[order]])
        if rc.shape[1] > 1 and np.any(np.all(rc[:, 1:] == rc[:, :-1], axis=0)):
            raise RuntimeError("duplicate entries in a sparsity pattern")
        self.perm = order
        indptr = np.zeros(self.shape[1] + 1, dtype=np.int64)
        np.add.at(indptr, c[order] + 1, 1)
        self.indptr = np.cumsum(indptr)
        self.indices = r[order]

    def matrix(self, data):
        import scipy.sparse as sp

        return sp.csc_matrix((data, self.indices.copy(), self.indptr.copy()), shape=self.shape)

    def values(self, blocks):
        """``blocks[i]``: array (n_i, *mask_i.shape) for batch i -> data in CSC order."""
        parts = [np.asarray(b, dtype=float)[:, m].ravel() for b, (m, _) in zip(blocks, self.batches)]
        v = np.concatenate(parts) if parts else np.zeros(0)
        return v[self.perm]


# ---------------------------------------------------------------------- the structured QP
class StructuredQP:
    """The sparse MPC QP of one :class:`MPCProblem`, built once on OSQP.

    Parameters
    ----------
    problem : MPCProblem
    cz_mask : ndarray of bool, shape (nz, nx)
        Structural pattern of the cost-output Jacobian.
    varying : bool
        Whether A_k, B_k and the cost Hessian change between samples (Px/Ax updates).
    """

    def __init__(self, problem: MPCProblem, cz_mask, *, settings: OSQPSettings, varying: bool):
        import osqp

        self.problem = problem
        p = problem
        N, nx, nu = p.horizon, p.nx, 2
        c = p.constraints
        self.N, self.nx, self.nu = N, nx, nu
        self.varying = varying
        W = p.cost_weight
        self.W = W
        self.Cw = p.deflection_matrix()
        # state scaling x = T xi with T = L^-T, P = L L^T: the terminal weight becomes the identity.
        # The terminal weight of the lightly damped arm is very ill-conditioned; without this
        # (block-diagonal, sparsity-preserving) change of variables OSQP needs 10-20x more iterations.
        Pt = 0.5 * (p.terminal + p.terminal.T)
        try:
            Lc = np.linalg.cholesky(Pt + 1e-12 * np.max(np.abs(Pt)) * np.eye(nx))
        except np.linalg.LinAlgError:
            Lc = np.diag(np.sqrt(np.maximum(np.diag(Pt), 1e-9)))
        self.Ti = Lc.T
        self.T = np.linalg.inv(Lc.T)
        # ------------------------------------------------ variable layout
        self.ix0 = 0
        self.iu0 = (N + 1) * nx
        nvar = self.iu0 + N * nu
        self.bounds = [(nm, *p.bound_limits(nm, lo, hi), soft, p.bound_matrix(nm) @ self.T)
                       for nm, lo, hi, soft in c.output_bounds()]
        self.slack_of = {}
        for nm, _, _, soft, CT in self.bounds:
            if soft:
                self.slack_of[nm] = nvar
                nvar += CT.shape[0] * N
        self.ns = nvar - self.iu0 - N * nu
        self.nvar = nvar
        # ------------------------------------------------ Hessian pattern (upper)
        Pp = _Pattern((nvar, nvar), upper=True)
        hx_mask = np.triu(np.ones((nx, nx), bool))
        self.hx_mask = hx_mask
        Pp.add(np.arange(N) * nx, np.arange(N) * nx, hx_mask)                       # 0: stage x
        Pp.add([N * nx], [N * nx], np.triu(np.ones((nx, nx), bool)))                 # 1: terminal
        Pp.add(self.iu0 + np.arange(N) * nu, self.iu0 + np.arange(N) * nu, np.triu(np.ones((nu, nu), bool)))  # 2
        if N > 1:
            Pp.add(self.iu0 + np.arange(N - 1) * nu, self.iu0 + np.arange(1, N) * nu, np.ones((nu, nu), bool))  # 3
        if self.ns:
            Pp.add(np.arange(self.iu0 + N * nu, nvar), np.arange(self.iu0 + N * nu, nvar), np.ones((1, 1), bool))  # 4
        Pp.finalize()
        self.Pp = Pp
        self._constraint_pattern(p, c, N, nx, nu, nvar)
        # constant parts
        self.S = p.weights.torque_rate / p.dt
        self.R = p.weights.torque * p.dt
        self.settings = settings
        self.solver = osqp.OSQP()
        self._osqp = osqp
        self.setup_count = 0
        self._P_cache = None
        self._A_cache = None

    def _constraint_pattern(self, p, c, N, nx, nu, nvar):
        rows = 0
        Ap = _Pattern((0, nvar))  # shape fixed after counting rows
        self.row_init = rows
        Ap.add([rows], [0], np.eye(nx, dtype=bool))                                 # 0: dx_0
        rows += nx
        self.row_dyn = rows
        rdyn = rows + np.arange(N) * nx
        Ap.add(rdyn, np.arange(N) * nx, np.ones((nx, nx), bool))                     # 1: A_k
        Ap.add(rdyn, self.iu0 + np.arange(N) * nu, np.ones((nx, nu), bool))          # 2: B_k
        Ap.add(rdyn, np.arange(1, N + 1) * nx, np.eye(nx, dtype=bool))               # 3: -I
        rows += N * nx
        self.row_u = None
        if c.torque is not None:
            self.row_u = rows
            Ap.add(rows + np.arange(N) * nu, self.iu0 + np.arange(N) * nu, np.eye(nu, dtype=bool))  # 4
            rows += N * nu
        self.row_du = None
        if c.torque_rate is not None:
            self.row_du = rows
            Ap.add(rows + np.arange(N) * nu, self.iu0 + np.arange(N) * nu, np.eye(nu, dtype=bool))  # 5: +du_k
            if N > 1:
                Ap.add(rows + np.arange(1, N) * nu, self.iu0 + np.arange(N - 1) * nu, np.eye(nu, dtype=bool))  # 6
            rows += N * nu
        self.row_of = {}
        k1 = np.arange(1, N + 1)
        for nm, _, _, soft, CT in self.bounds:
            self.row_of[nm] = rows
            cmask = np.abs(CT) > 0
            m = CT.shape[0]
            if soft:  # two rows per output: c + s >= lo, c - s <= hi
                i_s = self.slack_of[nm]
                for off in (0, m):
                    Ap.add(rows + (k1 - 1) * 2 * m + off, k1 * nx, cmask)
                    Ap.add(rows + (k1 - 1) * 2 * m + off, i_s + (k1 - 1) * m, np.eye(m, dtype=bool))
                rows += 2 * m * N
            else:
                Ap.add(rows + (k1 - 1) * m, k1 * nx, cmask)
                rows += m * N
        self.row_s = None
        if self.ns:
            self.row_s = rows
            Ap.add(rows + np.arange(self.ns), self.iu0 + N * nu + np.arange(self.ns), np.ones((1, 1), bool))
            rows += self.ns
        self.nrows = rows
        Ap.shape = (rows, nvar)
        Ap.finalize()
        self.Ap = Ap

    # ------------------------------------------------------------------ matrix values
    def _P_values(self, Cz):
        p, N = self.problem, self.N
        CzT = Cz @ self.T
        Hx = p.dt * np.einsum("kzi,zw,kwj->kij", CzT, self.W, CzT)
        S = self.S
        Hu = np.repeat((self.R + S)[None], N, axis=0)
        Hu[:-1] += S
        blocks = [2 * Hx, 2 * (self.T.T @ p.terminal @ self.T)[None], 2 * Hu]
        if N > 1:
            blocks.append(np.repeat((-2 * S)[None], N - 1, axis=0))
        if self.ns:
            blocks.append(np.full((self.ns, 1, 1), 2 * p.constraints.penalty_quadratic))
        return self.Pp.values(blocks)

    def _A_values(self, A, B):
        N, nx, nu = self.N, self.nx, self.nu
        blocks = [np.eye(nx)[None], self.Ti @ A @ self.T, self.Ti @ B, np.repeat(-np.eye(nx)[None], N, axis=0)]
        if self.row_u is not None:
            blocks.append(np.repeat(np.eye(nu)[None], N, axis=0))
        if self.row_du is not None:
            blocks.append(np.repeat(np.eye(nu)[None], N, axis=0))
            if N > 1:
                blocks.append(np.repeat(-np.eye(nu)[None], N - 1, axis=0))
        for _, _, _, soft, CT in self.bounds:
            Cb = np.repeat(CT[None], N, axis=0)
            one = np.eye(CT.shape[0])
            if soft:
                blocks += [Cb, np.repeat(one[None], N, axis=0), Cb, np.repeat(-one[None], N, axis=0)]
            else:
                blocks.append(Cb)
        if self.ns:
            blocks.append(np.ones((self.ns, 1, 1)))
        return self.Ap.values(blocks)

    # ------------------------------------------------------------------ vectors
    def _vectors(self, x, u_prev, xbar, ubar, r, zbar, Cz, zref, xref, uref):
        p, N, nx, nu = self.problem, self.N, self.nx, self.nu
        c = p.constraints
        q = np.zeros(self.nvar)
        ez = zbar - zref  # (N, nz)
        q[: N * nx] = (2 * p.dt * np.einsum("kzi,zw,kw->ki", Cz, self.W, ez) @ self.T).ravel()
        q[N * nx:(N + 1) * nx] = 2 * self.T.T @ (p.terminal @ (xbar[N] - xref[N]))
        d = np.diff(np.vstack([u_prev[None], ubar]), axis=0)  # (N, nu)
        gu = self.R @ (ubar - uref).T  # (nu, N)
        gu = gu.T + d @ self.S.T
        gu[:-1] -= d[1:] @ self.S.T
        q[self.iu0:self.iu0 + N * nu] = 2 * gu.ravel()
        if self.ns:
            q[self.iu0 + N * nu:] = c.penalty
        lo = np.empty(self.nrows)
        hi = np.empty(self.nrows)
        lo[:nx] = hi[:nx] = self.Ti @ (x - xbar[0])
        lo[self.row_dyn:self.row_dyn + N * nx] = hi[self.row_dyn:self.row_dyn + N * nx] = -(r @ self.Ti.T).ravel()
        if self.row_u is not None:
            um = np.asarray(c.torque)
            sl = slice(self.row_u, self.row_u + N * nu)
            lo[sl] = (-um[None] - ubar).ravel()
            hi[sl] = (um[None] - ubar).ravel()
        if self.row_du is not None:
            dm = np.asarray(c.torque_rate) * p.dt
            sl = slice(self.row_du, self.row_du + N * nu)
            lo[sl] = (-dm[None] - d).ravel()
            hi[sl] = (dm[None] - d).ravel()
        for nm, blo, bhi, soft, CT in self.bounds:
            vb = xbar[1:] @ (CT @ self.Ti).T
            self._bounds(lo, hi, self.row_of[nm], soft, blo[None] - vb, bhi[None] - vb)
        if self.ns:
            lo[self.row_s:] = 0.0
            hi[self.row_s:] = math.inf
        return q, np.maximum(lo, -1e30), np.minimum(hi, 1e30)

    def _bounds(self, lo, hi, row, soft, blo, bhi):
        N, m = self.N, blo.shape[1]
        if soft:
            blk_lo = np.full((N, 2 * m), -np.inf)
            blk_hi = np.full((N, 2 * m), np.inf)
            blk_lo[:, :m] = blo
            blk_hi[:, m:] = bhi
            lo[row:row + 2 * m * N] = blk_lo.ravel()
            hi[row:row + 2 * m * N] = blk_hi.ravel()
        else:
            lo[row:row + m * N] = blo.ravel()
            hi[row:row + m * N] = bhi.ravel()

    # ------------------------------------------------------------------ solve
    def solve(self, *, x, u_prev, xbar, ubar, A, B, r, zbar, Cz, zref, xref, uref, warm_x=None, warm_y=None):
        """Load the data (matrices only if they changed) and solve. Returns the OSQP result."""
        q, lo, hi = self._vectors(x, u_prev, xbar, ubar, r, zbar, Cz, zref, xref, uref)
        if self.setup_count == 0:
            Px = self._P_values(Cz)
            Ax = self._A_values(A, B)
            self.solver.setup(self.Pp.matrix(Px), q, self.Ap.matrix(Ax), lo, hi, verbose=False,
                              warm_starting=True, **self.settings.as_dict())
            self.setup_count += 1
        else:
            kw = {}
            if self.varying:
                kw["Px"] = self._P_values(Cz)
                kw["Ax"] = self._A_values(A, B)
            self.solver.update(q=q, l=lo, u=hi, **kw)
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

    def split(self, z):
        """QP solution -> state and torque deviations (dX (N + 1, nx), dU (N, nu))."""
        N, nx, nu = self.N, self.nx, self.nu
        return z[:(N + 1) * nx].reshape(N + 1, nx) @ self.T.T, z[self.iu0:self.iu0 + N * nu].reshape(N, nu)

    def primal(self, dX, dU):
        """Deviations -> a QP primal vector (slacks zero), e.g. for warm starts."""
        z = np.zeros(self.nvar)
        z[:(self.N + 1) * self.nx] = (dX @ self.Ti.T).ravel()
        z[self.iu0:self.iu0 + self.N * self.nu] = dU.ravel()
        return z


