"""Linear MPC of the flexible arm on OSQP: a QP built once, updated per sample.

Two formulations of the same QP (:data:`FORMULATIONS`), both set up once and warm-started:

**condensed** (default for ``mode="fixed"``). The states are eliminated with the prediction
``dX = Phi dx0 + Gamma dU`` of the fixed linearisation; the decision variables are the ``2 N``
torques only (plus the slacks of soft bounds). ``H = Gamma' Qbar Gamma + Rbar + D' Sbar D``
(dense ``2N x 2N``) and the constraint matrix are built once; per sample only the linear term
(from ``dx0``, the references and the previous torque) and the bounds change. Torque bounds are
identity rows, torque-rate rows are bidiagonal, joint-range and deflection rows (dense rows of
``Gamma``) exist only when those constraints are set. Primal and dual are warm-started from the
previous solution shifted by one sample, row group by row group.

**sparse** (the only one for ``mode="ltv"``). All variables ``(dx_0..dx_N, du_0..du_(N-1),
slacks)`` are kept, in deviations from a linearisation trajectory (a fixed operating point, the
reference for the linear time-varying variant, or the previous plan in the nonlinear real-time
iteration)::

    dx_0 = x - xbar_0,   dx_(k+1) = A_k dx_k + B_k du_k + r_k,   r_k = Phi(xbar_k, ubar_k) - xbar_(k+1)

The sparsity pattern is fixed when the controller is built; every sample only ``q, l, u`` (and,
for time-varying models, the values ``Px``, ``Ax``) are updated. States are scaled by the
Cholesky factor of the terminal weight (see :class:`_StructuredQP`).

Why condensed is the default. Measured on the benchmark (``benchmarks/bench_mpc.py``: preset arm,
(0, 0) -> (0.5, 0.5) rad, ``|u| <= (0.3, 0.15)`` N m, N = 50, 100 Hz, OSQP 1.1, 2 cores; best of
repeated runs): the sparse QP (712 variables, 712 rows, dense 12 x 12 dynamics blocks) takes about
55 us per OSQP iteration and 65 (median) to 400 (saturated transient) iterations, i.e. a
median step of 1.4-3 ms and p99 of 6-17 ms. The condensed QP has a 100 x 100 dense Hessian and
100 identity rows (about 20 us per iteration) and needs about 25 (median) and at most 90
iterations: median 0.6-0.8 ms, p99 1.7-2.5 ms, the same closed-loop cost and no limit violation.
At 200 Hz it needs about 55 (median) and 130 iterations: median 1.2 ms, p99 2.6 ms (sparse:
2.1 ms and 9 ms).
Its Hessian is ill-conditioned (cond ~8e5 at 100 Hz, ~2e5 at 200 Hz) but OSQP's Ruiz
equilibration copes with that, since the torque rows stay simple boxes.

Options tried and not kept:

* a pre-stabilised prediction ``du = -K dx + v`` (``K`` the problem's LQR gain) optimising
  ``v``: the Hessian becomes well conditioned (cond ~1e3), but the torque bounds turn into dense
  lower-triangular rows ``Psi dx0 + Lambda v`` and OSQP needs about 8x more iterations
  (190 median, 2300 at most): median 5 ms. (``_CondensedQP(..., prestabilise=True)`` keeps it
  for reference.)
* OSQP settings: the duality-gap termination test of OSQP 1.x (``check_dualgap``) is switched
  off for the condensed QP (the primal and dual residual tests with ``eps_abs``/``eps_rel`` still
  decide): 25 instead of 30 median iterations. ``rho`` 0.01 or 1, a shorter adaptive-rho interval,
  fixed rho, more scaling passes or ``check_termination`` 1 or 10 did not help at 100 Hz
  (``check_termination=1`` doubles the time per iteration). Looser tolerances
  (``eps = 1e-3``) halve the step time but are the user's choice (:class:`OSQPSettings`).
* warm starts: shifting the dual with the primal matters most: 25 median iterations, against
  90 with the unshifted previous dual, 80 with a zero dual and 120 without warm start.
* LTV condensing: ``Gamma`` and ``H`` would change every sample (a dense re-factorisation per
  step), so ``mode="ltv"`` stays sparse.

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm, simulate
>>> from flexcontrol.mpc.problem import MPCProblem, MPCConstraints
>>> arm = Arm.from_preset()
>>> ocp = MPCProblem.create(arm, target=(0.2, 0.1), horizon=10, rate=100.0,
...                         constraints=MPCConstraints(torque=(0.5, 0.5)))
>>> mpc = LinearMPC(ocp)
>>> tr = simulate(arm, np.zeros(6), duration=0.2, controller=mpc, rate=100.0)
>>> bool(np.all(np.abs(tr.u) <= 0.5)), mpc.setup_count
(True, 1)
"""

from __future__ import annotations

import math
import time
import weakref

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.mpc.problem import MPCProblem, OSQPSettings, _StatsMixin

__all__ = ["LinearMPC", "MODES", "FORMULATIONS", "rk4_step_function"]

#: Linearisations of :class:`LinearMPC`.
MODES = ("fixed", "ltv")
#: QP formulations of :class:`LinearMPC`.
FORMULATIONS = ("condensed", "sparse")
#: OSQP settings of the condensed QP beyond :class:`OSQPSettings`.
_CONDENSED_OSQP = {"check_dualgap": False}

_RK4_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def rk4_step_function(arm, dt: float, steps: int, *, jacobians: bool = True):
    """CasADi function ``F(x, u) -> (x_next, dF/dx, dF/du)``: ``steps`` RK4 steps over ``dt`` s.

    With ``jacobians=False`` only ``x_next``. Built once per (arm, dt, steps) and cached.

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> F = rk4_step_function(Arm.from_preset(), 0.01, 2)
    >>> [np.asarray(v).shape for v in F(np.zeros(12), np.zeros(2))]
    [(12, 1), (12, 12), (12, 2)]
    """
    import casadi as ca

    cache = _RK4_CACHE.setdefault(arm, {})
    key = (float(dt), int(steps), bool(jacobians))
    if key in cache:
        return cache[key]
    f = arm.casadi_function("ode")
    nx = 2 * arm.nq
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", 2)
    from flexcontrol.sim.discretize import rk4

    xk = rk4(f, x, u, dt, steps)
    if jacobians:
        F = ca.Function("rk4_step", [x, u], [xk, ca.jacobian(xk, x), ca.jacobian(xk, u)], ["x", "u"],
                        ["x_next", "A", "B"])
    else:
        F = ca.Function("rk4_next", [x, u], [xk], ["x", "u"], ["x_next"])
    cache[key] = F
    return F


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
        import scipy.sparse as sp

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
class _StructuredQP:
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
        nq = p.arm.nq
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
        self.has_theta = c.theta1 is not None or c.theta2 is not None
        self.has_defl = c.deflection is not None
        self.soft_theta = self.has_theta and "theta" in c.soft
        self.soft_defl = self.has_defl and "deflection" in c.soft
        self.is_theta = nvar
        if self.soft_theta:
            nvar += 2 * N
        self.is_defl = nvar
        if self.soft_defl:
            nvar += 2 * N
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
        # ------------------------------------------------ constraint pattern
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
        Sel = np.zeros((2, nx))
        Sel[0, 0] = Sel[1, 1] = 1.0
        self.SelT = Sel @ self.T
        self.CwT = self.Cw @ self.T
        selmask = np.abs(self.SelT) > 0
        self.row_th = None
        if self.has_theta:
            self.row_th = rows
            k1 = np.arange(1, N + 1)
            if self.soft_theta:  # two rows per joint: theta + s >= lo, theta - s <= hi
                Ap.add(rows + (k1 - 1) * 4, k1 * nx, selmask)
                Ap.add(rows + (k1 - 1) * 4 + 2, k1 * nx, selmask)
                Ap.add(rows + (k1 - 1) * 4, self.is_theta + (k1 - 1) * 2, np.eye(2, dtype=bool))
                Ap.add(rows + (k1 - 1) * 4 + 2, self.is_theta + (k1 - 1) * 2, np.eye(2, dtype=bool))
                rows += 4 * N
            else:
                Ap.add(rows + (k1 - 1) * 2, k1 * nx, selmask)
                rows += 2 * N
        self.row_w = None
        wmask = np.abs(self.CwT) > 0
        if self.has_defl:
            self.row_w = rows
            k1 = np.arange(1, N + 1)
            if self.soft_defl:
                Ap.add(rows + (k1 - 1) * 4, k1 * nx, wmask)
                Ap.add(rows + (k1 - 1) * 4 + 2, k1 * nx, wmask)
                Ap.add(rows + (k1 - 1) * 4, self.is_defl + (k1 - 1) * 2, np.eye(2, dtype=bool))
                Ap.add(rows + (k1 - 1) * 4 + 2, self.is_defl + (k1 - 1) * 2, np.eye(2, dtype=bool))
                rows += 4 * N
            else:
                Ap.add(rows + (k1 - 1) * 2, k1 * nx, wmask)
                rows += 2 * N
        self.row_s = None
        if self.ns:
            self.row_s = rows
            Ap.add(rows + np.arange(self.ns), self.iu0 + N * nu + np.arange(self.ns), np.ones((1, 1), bool))
            rows += self.ns
        self.nrows = rows
        Ap.shape = (rows, nvar)
        Ap.finalize()
        self.Ap = Ap
        self.wmask = wmask
        self.Sel = Sel
        # constant parts
        self.S = p.weights.torque_rate / p.dt
        self.R = p.weights.torque * p.dt
        self.settings = settings
        self.solver = osqp.OSQP()
        self._osqp = osqp
        self.setup_count = 0
        self._P_cache = None
        self._A_cache = None

    # ------------------------------------------------------------------ matrix values
    def _P_values(self, Cz):
        p, N, nx, nu = self.problem, self.N, self.nx, self.nu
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
        one2 = np.eye(2)
        for has, soft, C in ((self.has_theta, self.soft_theta, self.SelT),
                             (self.has_defl, self.soft_defl, self.CwT)):
            if not has:
                continue
            Cb = np.repeat(C[None], N, axis=0)
            if soft:
                blocks += [Cb, Cb, np.repeat(one2[None], N, axis=0), np.repeat(-one2[None], N, axis=0)]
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
        inf = math.inf
        if self.has_theta:
            rng = [c.theta1 or (-inf, inf), c.theta2 or (-inf, inf)]
            tlo = np.array([rng[0][0], rng[1][0]])
            thi = np.array([rng[0][1], rng[1][1]])
            th = xbar[1:, :2]
            self._bounds(lo, hi, self.row_th, self.soft_theta, tlo[None] - th, thi[None] - th)
        if self.has_defl:
            wm = np.asarray(c.deflection)
            wb = xbar[1:] @ self.Cw.T
            self._bounds(lo, hi, self.row_w, self.soft_defl, -wm[None] - wb, wm[None] - wb)
        if self.ns:
            lo[self.row_s:] = 0.0
            hi[self.row_s:] = inf
        return q, np.maximum(lo, -1e30), np.minimum(hi, 1e30)

    def _bounds(self, lo, hi, row, soft, blo, bhi):
        N = self.N
        if soft:
            blk_lo = np.full((N, 4), -np.inf)
            blk_hi = np.full((N, 4), np.inf)
            blk_lo[:, :2] = blo
            blk_hi[:, 2:] = bhi
            lo[row:row + 4 * N] = blk_lo.ravel()
            hi[row:row + 4 * N] = blk_hi.ravel()
        else:
            lo[row:row + 2 * N] = blo.ravel()
            hi[row:row + 2 * N] = bhi.ravel()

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


# ---------------------------------------------------------------------- the condensed QP
class _CondensedQP:
    """The condensed MPC QP of one time-invariant linearisation, built once on OSQP.

    Decision variables: the ``2 N`` torque variables ``v`` (and the slacks of soft bounds). The
    predictions are affine in the start deviation ``dx0`` and in ``v``::

        dX_(1..N) = Phi dx0 + Gamma v,      dU = Psi dx0 + Lambda v

    With ``prestabilise`` the torques are ``du_k = -K dx_k + v_k`` (``K`` the problem's LQR
    gain), so that ``Gamma`` is built from the stable ``A - B K``; otherwise ``v = dU``
    (``Psi = 0``, ``Lambda = I``). The Hessian and the constraint matrix are constant; per
    sample only the linear term and the bounds change.

    Parameters
    ----------
    problem : MPCProblem
    A, B : ndarray
        The ZOH linearisation (nx x nx, nx x 2).
    Cz : ndarray
        Cost-output Jacobian at the linearisation point.
    xbar, zbar : ndarray
        Linearisation state and its cost outputs.
    settings : OSQPSettings
    prestabilise : bool
    """

    varying = False

    def __init__(self, problem: MPCProblem, A, B, Cz, xbar, zbar, *, settings: OSQPSettings,
                 prestabilise: bool = False, extra_settings: dict | None = None):
        import osqp
        import scipy.sparse as sp

        p = problem
        c = p.constraints
        N, nx, nu = p.horizon, p.nx, 2
        self.problem, self.N, self.nx, self.nu = p, N, nx, nu
        self.xbar, self.zbar = np.asarray(xbar, float), np.asarray(zbar, float)
        self.prestabilise = prestabilise
        K = np.asarray(p.lqr_gain) if prestabilise else np.zeros((nu, nx))
        self.K = K
        Acl = A - B @ K
        # ------------------------------------------------ prediction matrices
        # X_k = Phi_k dx0 + sum_j G_(k,j) v_j (k = 0..N); U_k = -K X_k + v_k
        Phi = np.empty((N + 1, nx, nx))
        Phi[0] = np.eye(nx)
        for k in range(N):
            Phi[k + 1] = Acl @ Phi[k]
        AkB = np.einsum("kij,jl->kil", Phi[:N], B)  # Acl^k B, k = 0..N-1
        G = np.zeros((N + 1, nx, N, nu))
        for k in range(1, N + 1):
            for j in range(k):
                G[k, :, j, :] = AkB[k - 1 - j]
        G = G.reshape(N + 1, nx, N * nu)
        Lam = np.eye(N * nu) - np.einsum("ij,kjl->kil", K, G[:N]).reshape(N * nu, N * nu)
        Psi = -np.einsum("ij,kjl->kil", K, Phi[:N]).reshape(N * nu, nx)
        self.Phi, self.G, self.Lam, self.Psi = Phi, G, Lam, Psi
        # ------------------------------------------------ cost
        W = p.cost_weight
        self.W = W
        self.Cz = Cz
        nz = Cz.shape[0]
        self.nz = nz
        Wz = p.dt * Cz.T @ W @ Cz                       # stage weight on dx_k
        R = p.weights.torque * p.dt
        S = p.weights.torque_rate / p.dt
        self.R, self.S = R, S
        Pt = p.terminal
        Gs = G[1:N]                                      # stages 1..N-1
        GN = G[N]
        Hx = np.einsum("kia,ij,kjb->ab", Gs, Wz, Gs) + GN.T @ Pt @ GN
        D = np.eye(N * nu) - np.eye(N * nu, k=-nu)       # (D U)_k = u_k - u_(k-1)
        self.D = D
        Rb = np.kron(np.eye(N), R)
        Sb = np.kron(np.eye(N), S)
        DL = D @ Lam
        H = Hx + Lam.T @ Rb @ Lam + DL.T @ Sb @ DL
        H = 0.5 * (H + H.T)
        # linear term q = Fx dx0 + Fz ez + FN eN + Fu eu + Fd d0 (all times 2)
        #   ez_k = zbar - zref_k (k = 1..N-1), eN = xbar - xref_N, eu = ubar - uref, d0 = D ubar - e0
        PhiS, PhiN = Phi[1:N], Phi[N]
        Fx = (np.einsum("kia,ij,kjb->ab", Gs, Wz, PhiS) + GN.T @ Pt @ PhiN
              + Lam.T @ Rb @ Psi + DL.T @ Sb @ (D @ Psi))
        Fz = p.dt * np.einsum("kia,zi,zw->akw", Gs, Cz, W).reshape(N * nu, (N - 1) * nz)
        self.Fx, self.Fz = 2 * Fx, 2 * Fz
        self.FN = 2 * GN.T @ Pt
        self.Fu = 2 * Lam.T @ Rb
        self.Fd = 2 * DL.T @ Sb
        # ------------------------------------------------ constraints (rows grouped per stage)
        nv = N * nu
        self.has_theta = c.theta1 is not None or c.theta2 is not None
        self.has_defl = c.deflection is not None
        self.soft_theta = self.has_theta and "theta" in c.soft
        self.soft_defl = self.has_defl and "deflection" in c.soft
        nvar = nv
        self.is_theta = nvar
        nvar += 2 * N if self.soft_theta else 0
        self.is_defl = nvar
        nvar += 2 * N if self.soft_defl else 0
        self.nv, self.nvar, self.ns = nv, nvar, nvar - nv
        blocks, self.groups = [], []      # groups: (first row, rows per stage) for dual shifting
        rows = 0

        def add(M, per_stage):
            nonlocal rows
            self.groups.append((rows, per_stage))
            blocks.append(M)
            rows += M.shape[0]
            return rows - M.shape[0]

        pad = lambda M: np.hstack([M, np.zeros((M.shape[0], nvar - M.shape[1]))])  # noqa: E731
        self.row_u = add(pad(Lam), nu) if c.torque is not None else None
        self.row_du = add(pad(DL), nu) if c.torque_rate is not None else None
        Sel = np.zeros((2, nx))
        Sel[0, 0] = Sel[1, 1] = 1.0
        self.Sel, self.Cw = Sel, p.deflection_matrix()
        self.row_th = self.row_w = None
        for name, has, soft, C, i_s in (("th", self.has_theta, self.soft_theta, Sel, self.is_theta),
                                        ("w", self.has_defl, self.soft_defl, self.Cw, self.is_defl)):
            if not has:
                continue
            CG = np.einsum("ij,kjl->kil", C, G[1:]).reshape(2 * N, nv)
            if soft:  # per stage: c + s >= lo (2 rows), c - s <= hi (2 rows)
                M = np.zeros((4 * N, nvar))
                Is = np.eye(2 * N).reshape(N, 2, 2 * N)
                M.reshape(N, 4, nvar)[:, :2, :nv] = CG.reshape(N, 2, nv)
                M.reshape(N, 4, nvar)[:, 2:, :nv] = CG.reshape(N, 2, nv)
                M.reshape(N, 4, nvar)[:, :2, i_s:i_s + 2 * N] = Is
                M.reshape(N, 4, nvar)[:, 2:, i_s:i_s + 2 * N] = -Is
                r0 = add(M, 4)
            else:
                r0 = add(pad(CG), 2)
            if name == "th":
                self.row_th = r0
            else:
                self.row_w = r0
        self.row_s = None
        if self.ns:
            self.row_s = add(np.hstack([np.zeros((self.ns, nv)), np.eye(self.ns)]), 0)
        self.nrows = rows
        Hfull = np.zeros((nvar, nvar))
        Hfull[:nv, :nv] = 2 * H
        if self.ns:
            Hfull[nv:, nv:] = 2 * p.constraints.penalty_quadratic * np.eye(self.ns)
        Amat = np.vstack(blocks) if blocks else np.zeros((0, nvar))
        Amat[np.abs(Amat) < 1e-14 * max(1.0, np.max(np.abs(Amat), initial=0.0))] = 0.0
        self.H = Hfull
        self.Amat = Amat
        self._Hcsc = sp.triu(sp.csc_matrix(Hfull), format="csc")
        self._Acsc = sp.csc_matrix(Amat)
        self.q_slack = np.full(self.ns, c.penalty)
        opts = settings.as_dict()
        opts.update(extra_settings or {})
        self.settings = settings
        self._opts = opts
        self.solver = osqp.OSQP()
        self._osqp = osqp
        self.setup_count = 0
        inf = math.inf
        rng = [c.theta1 or (-inf, inf), c.theta2 or (-inf, inf)]
        self._tlo = np.array([rng[0][0], rng[1][0]])
        self._thi = np.array([rng[0][1], rng[1][1]])

    # ------------------------------------------------------------------ vectors
    def _vectors(self, dx0, u_prev, ubar, zref, xref, uref):
        p, N, nu = self.problem, self.N, self.nu
        c = p.constraints
        ez = (self.zbar[None] - zref[1:N]).ravel()
        eN = self.xbar - xref[N]
        eu = (ubar - uref).ravel()
        d0 = np.diff(np.vstack([u_prev[None], ubar]), axis=0)  # (N, nu): D ubar - e0
        q = np.empty(self.nvar)
        q[:self.nv] = self.Fx @ dx0 + self.Fz @ ez + self.FN @ eN + self.Fu @ eu + self.Fd @ d0.ravel()
        q[self.nv:] = self.q_slack
        lo = np.empty(self.nrows)
        hi = np.empty(self.nrows)
        psi = self.Psi @ dx0
        if self.row_u is not None:
            um = np.asarray(c.torque)
            sl = slice(self.row_u, self.row_u + N * nu)
            lo[sl] = (-um[None] - ubar).ravel() - psi
            hi[sl] = (um[None] - ubar).ravel() - psi
        if self.row_du is not None:
            dm = np.asarray(c.torque_rate) * p.dt
            sl = slice(self.row_du, self.row_du + N * nu)
            dpsi = self.D @ psi
            lo[sl] = (-dm[None] - d0).ravel() - dpsi
            hi[sl] = (dm[None] - d0).ravel() - dpsi
        if self.has_theta or self.has_defl:
            X0 = self.xbar[None] + np.einsum("kij,j->ki", self.Phi[1:], dx0)  # (N, nx) free response
            if self.has_theta:
                th = X0[:, :2]
                self._bounds(lo, hi, self.row_th, self.soft_theta, self._tlo[None] - th, self._thi[None] - th)
            if self.has_defl:
                wm = np.asarray(c.deflection)
                wb = X0 @ self.Cw.T
                self._bounds(lo, hi, self.row_w, self.soft_defl, -wm[None] - wb, wm[None] - wb)
        if self.ns:
            lo[self.row_s:] = 0.0
            hi[self.row_s:] = math.inf
        return q, np.maximum(lo, -1e30), np.minimum(hi, 1e30)

    _bounds = _StructuredQP._bounds

    # ------------------------------------------------------------------ solve
    def solve(self, *, dx0, u_prev, ubar, zref, xref, uref, warm_x=None, warm_y=None):
        q, lo, hi = self._vectors(dx0, u_prev, ubar, zref, xref, uref)
        if self.setup_count == 0:
            self.solver.setup(self._Hcsc, q, self._Acsc, lo, hi, verbose=False, warm_starting=True, **self._opts)
            self.setup_count += 1
        else:
            self.solver.update(q=q, l=lo, u=hi)
        if warm_x is not None:
            self.solver.warm_start(x=warm_x, y=warm_y)
        return self.solver.solve(raise_error=False)

    accepted = _StructuredQP.accepted

    def split(self, z, dx0):
        """QP solution -> state and torque deviations (dX (N + 1, nx), dU (N, nu))."""
        v = z[:self.nv]
        dX = np.einsum("kij,j->ki", self.Phi, dx0) + self.G @ v
        dU = (self.Psi @ dx0 + self.Lam @ v).reshape(self.N, self.nu)
        return dX, dU

    def shift(self, z, y, s):
        """Primal and dual of a previous solution moved ``s`` samples on (last stage held)."""
        N, nu = self.N, self.nu
        v = z[:self.nv].reshape(N, nu)
        idx = np.minimum(np.arange(s, s + N), N - 1)
        vs = v[idx]
        if self.prestabilise:
            vs[np.arange(s, s + N) > N - 1] = 0.0  # beyond the plan: the LQR
        zs = z.copy()
        zs[:self.nv] = vs.ravel()
        if self.ns:
            sl = z[self.nv:].reshape(-1, N, 2)
            zs[self.nv:] = sl[:, idx].ravel()
        ys = y.copy()
        for r0, m in self.groups:
            if m == 0:
                continue
            blk = y[r0:r0 + N * m].reshape(N, m)
            ys[r0:r0 + N * m] = blk[idx].ravel()
        if self.row_s is not None:
            ys[self.row_s:] = y[self.row_s:].reshape(-1, N, 2)[:, idx].ravel()
        return zs, ys


# ---------------------------------------------------------------------- shared controller logic
class _MPCBase(_StatsMixin):
    """Sample bookkeeping, fallback policy and statistics of the MPC controllers."""

    def _init_common(self, problem):
        if not isinstance(problem, MPCProblem):
            raise InputError("problem", type(problem).__name__, "must be an MPCProblem (see MPCProblem.create)")
        self.problem = problem
        self.stats: list[dict] = []
        lim = problem.constraints.torque
        self._umax = None if lim is None else np.asarray(lim, dtype=float)

    def _sample(self, t):
        if not (isinstance(t, (int, float, np.floating)) and math.isfinite(t)):
            raise InputError("t", t, "must be a finite time in s")
        return max(0, int(round(float(t) * self.problem.rate)))

    def _state(self, x):
        x = np.asarray(x, dtype=float).ravel()
        if x.shape != (self.problem.nx,):
            raise InputError("x", x.shape, f"must be the full state ({self.problem.nx} values)")
        return x

    def _clip(self, u):
        return u if self._umax is None else np.clip(u, -self._umax, self._umax)

    def _fallback(self, k, x):
        """Shifted previous plan if it covers sample k, else the saturated LQR."""
        if self._plan is not None:
            j = k - self._plan_k
            if 0 <= j < len(self._plan):
                u = self._plan[j]
                if np.all(np.isfinite(u)):
                    return self._clip(u.copy()), "shifted-plan"
        Xr, Ur = self.problem.reference_window(k, 0)
        u = Ur[0] - self.problem.lqr_gain @ (x - Xr[0]) if len(Ur) else -self.problem.lqr_gain @ (x - Xr[0])
        u = np.where(np.isfinite(u), u, 0.0)
        return self._clip(u), "lqr"

    def _start_violation(self, x) -> str | None:
        try:
            self.problem.check_start(x)
        except InputError as err:
            return str(err)
        return None

    @property
    def setup_count(self) -> int:
        """How many times the underlying solver was set up (1 after the first sample)."""
        return self._qp.setup_count if getattr(self, "_qp", None) is not None else 0


# ---------------------------------------------------------------------- linear MPC
class LinearMPC(_MPCBase):
    """Linear MPC on OSQP (condensed or sparse QP, built once, warm-started).

    Parameters
    ----------
    problem : MPCProblem
        The OCP (weights, constraints, reference, horizon, rate).
    mode : {"fixed", "ltv"}
        ``"fixed"``: one ZOH linearisation at ``theta`` (default: the final reference
        configuration at rest); ``"ltv"``: a ZOH linearisation at every reference sample
        ``(x_ref[k], u_ref[k])`` (computed once here), with the one-step defects of the
        reference under the nonlinear model in the dynamics constraints.
    theta : (float, float), optional
        Linearisation configuration for ``"fixed"``, rad.
    settings : OSQPSettings, optional
        Solver settings (real-time defaults).
    warm_start : bool
        Warm-start each QP from the shifted previous solution (else from zero).
    formulation : {"condensed", "sparse"} or None
        QP formulation (see the module notes). None: the faster one for ``mode``, ``"condensed"``
        for ``"fixed"`` and ``"sparse"`` for ``"ltv"`` (the only one there). The formulation used
        is the attribute ``formulation``.

    Notes
    -----
    Torques returned are clipped to the torque limits (the QP meets them to OSQP's tolerance);
    if a QP fails, the shifted previous plan (or, beyond it, the saturated LQR) is applied and
    ``fallback`` is set in the statistics. Both formulations solve the same QP; the objective in
    the statistics is OSQP's, without the terms constant in the decision variables, so it
    differs between them by a constant.

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> from flexcontrol.mpc.problem import MPCProblem
    >>> mpc = LinearMPC(MPCProblem.create(Arm.from_preset(), target=(0.1, 0.0), horizon=5))
    >>> u = mpc(0.0, np.zeros(12))
    >>> u.shape, bool(u[0] > 0), mpc.statistics().status.tolist()
    ((2,), True, ['solved'])
    """

    def __init__(self, problem: MPCProblem, *, mode: str = "fixed", theta=None,
                 settings: OSQPSettings | None = None, warm_start: bool = True,
                 formulation: str | None = None):
        from flexcontrol.linear.system import check_configuration, linearize_matrices

        self._init_common(problem)
        if mode not in MODES:
            raise InputError("mode", mode, f"must be one of {', '.join(MODES)}")
        if formulation is None:
            formulation = "condensed" if mode == "fixed" else "sparse"
        if formulation not in FORMULATIONS:
            raise InputError("formulation", formulation, f"must be one of {', '.join(FORMULATIONS)}")
        if formulation == "condensed" and mode != "fixed":
            raise InputError("formulation", formulation, "applies to mode='fixed' only (use 'sparse' for 'ltv')")
        self.formulation = formulation
        settings = OSQPSettings() if settings is None else settings
        if not isinstance(settings, OSQPSettings):
            raise InputError("settings", type(settings).__name__, "must be an OSQPSettings")
        if not isinstance(warm_start, bool):
            raise InputError("warm_start", warm_start, "must be True or False")
        self.mode, self.settings, self.warm = mode, settings, warm_start
        p = problem
        arm, nx, nq = p.arm, p.nx, p.arm.nq
        groups = (p.output,)
        self._zref_all = p.cost_outputs(p.x_ref)
        if mode == "fixed":
            if theta is not None:
                th = check_configuration(arm, theta)
            else:
                th = p.x_ref[-1, :2]
            lm = linearize_matrices(arm, th, dt=p.dt, outputs=groups)
            self._lin = lm
            self._A = np.repeat(lm.A[None], p.horizon, axis=0)
            self._B = np.repeat(lm.B[None], p.horizon, axis=0)
            Cz = self._cz(lm.C)
            self._Cz = np.repeat(Cz[None], p.horizon, axis=0)
            self._zbar = p.cost_outputs(lm.x[None])[0]
            self._xlin = lm.x.copy()
            cz_mask = np.abs(Cz) > 0
        else:
            if theta is not None:
                raise InputError("theta", theta, "applies to mode='fixed' only")
            F = rk4_step_function(arm, p.dt, 8)
            M = p.x_ref.shape[0]
            As, Bs, Cs = [], [], []
            for k in range(M):
                lm = linearize_matrices(arm, x=p.x_ref[k], u=p.u_ref[k], dt=p.dt, outputs=groups)
                As.append(lm.A)
                Bs.append(lm.B)
                Cs.append(self._cz(lm.C))
            self._As, self._Bs, self._Cs = np.array(As), np.array(Bs), np.array(Cs)
            Fm = F.map(M)
            Xn = np.asarray(Fm(p.x_ref.T, p.u_ref.T)[0]).T
            nxt = p.x_ref[np.minimum(np.arange(1, M + 1), M - 1)]
            self._defect = Xn - nxt
            cz_mask = np.abs(self._Cs).max(axis=0) > 0
            if p.output == "tip":
                cz_mask[:2, :nq] = True
        if formulation == "condensed":
            self._qp = _CondensedQP(p, lm.A, lm.B, Cz, self._xlin, self._zbar, settings=settings,
                                    extra_settings=_CONDENSED_OSQP)
        else:
            self._qp = _StructuredQP(p, cz_mask, settings=settings, varying=(mode == "ltv"))
        self.reset()

    def _cz(self, C):
        return np.vstack([C, np.eye(self.problem.nx)[2:]])

    def reset(self) -> None:
        """Forget the previous plan and the statistics (the QP itself is kept)."""
        self.stats = []
        self._plan = None
        self._plan_k = 0
        self._plan_X = None
        self._prev_y = None
        self._prev_z = None
        self._u_prev = np.zeros(2)

    def __call__(self, t: float, x) -> np.ndarray:
        t0 = time.perf_counter()
        p = self.problem
        k = self._sample(t)
        x = self._state(x)
        N = p.horizon
        Xr, Ur = p.reference_window(k, N)
        M = p.x_ref.shape[0]
        zref = self._zref_all[np.minimum(np.arange(k, k + N), M - 1)]
        if self.formulation == "condensed":
            return self._step_condensed(t0, t, k, x, Xr, Ur, zref)
        if self.mode == "fixed":
            xbar = np.repeat(self._xlin[None], N + 1, axis=0)
            ubar = np.zeros((N, 2))
            A, B, Cz = self._A, self._B, self._Cz
            zbar = np.repeat(self._zbar[None], N, axis=0)
            r = np.zeros((N, p.nx))
        else:
            ix = np.minimum(np.arange(k, k + N), M - 1)
            xbar, ubar = Xr, Ur
            A, B, Cz = self._As[ix], self._Bs[ix], self._Cs[ix]
            zbar = zref
            r = self._defect[ix]
        warm_x = warm_y = None
        if self.warm and self._plan_X is not None:
            s = k - self._plan_k
            Xs = self._plan_X[np.minimum(np.arange(s, s + N + 1), N)]
            Us = self._plan[np.minimum(np.arange(s, s + N), N - 1)]
            warm_x = self._qp.primal(Xs - xbar, Us - ubar)
            warm_y = self._prev_y
        elif not self.warm and self._qp.setup_count:
            warm_x, warm_y = np.zeros(self._qp.nvar), np.zeros(self._qp.nrows)
        start_issue = self._start_violation(x) if not self.stats else None
        res = self._qp.solve(x=x, u_prev=self._u_prev, xbar=xbar, ubar=ubar, A=A, B=B, r=r, zbar=zbar, Cz=Cz,
                             zref=zref, xref=Xr, uref=Ur, warm_x=warm_x, warm_y=warm_y)
        ok = self._qp.accepted(res)
        if ok:
            dX, dU = self._qp.split(res.x)
            U = ubar + dU
            self._plan, self._plan_X, self._plan_k = U.copy(), xbar + dX, k
            self._prev_y = np.array(res.y, copy=True)
        return self._finish(t0, t, k, x, res, ok, start_issue)

    def _step_condensed(self, t0, t, k, x, Xr, Ur, zref):
        qp, N = self._qp, self.problem.horizon
        dx0 = x - self._xlin
        ubar = np.zeros((N, 2))
        warm_x = warm_y = None
        if self.warm and self._prev_z is not None:
            warm_x, warm_y = qp.shift(self._prev_z, self._prev_y, k - self._plan_k)
        elif not self.warm and qp.setup_count:
            warm_x, warm_y = np.zeros(qp.nvar), np.zeros(qp.nrows)
        start_issue = self._start_violation(x) if not self.stats else None
        res = qp.solve(dx0=dx0, u_prev=self._u_prev, ubar=ubar, zref=zref, xref=Xr, uref=Ur,
                       warm_x=warm_x, warm_y=warm_y)
        ok = qp.accepted(res)
        if ok:
            dX, dU = qp.split(res.x, dx0)
            self._plan, self._plan_X, self._plan_k = ubar + dU, self._xlin + dX, k
            self._prev_z = np.array(res.x, copy=True)
            self._prev_y = np.array(res.y, copy=True)
        return self._finish(t0, t, k, x, res, ok, start_issue)

    def _finish(self, t0, t, k, x, res, ok, start_issue):
        """Torque of this step (first planned torque, or the fallback) and its statistics."""
        if ok:
            u, how = self._clip(self._plan[0].copy()), ""
        else:
            u, how = self._fallback(k, x)
        status = res.info.status
        if start_issue is not None:
            status = f"infeasible-start: {start_issue}; {status}"
        self._u_prev = u.copy()
        self._record(t=float(t), solve_time=time.perf_counter() - t0, solver_time=float(res.info.run_time),
                     iterations=int(res.info.iter), status=status,
                     objective=float(res.info.obj_val) if ok else math.nan, fallback=not ok, fallback_kind=how,
                     u=u.copy())
        return u
