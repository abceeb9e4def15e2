"""The condensed MPC QP on DAQP, a dual active-set solver for dense QPs (the default).

Same QP as :class:`~flexcontrol.mpc.condensed.CondensedQP` (same condensing, same cost and
constraints), laid out for DAQP: the torque bounds are simple bounds, the torque-rate and output
rows are general rows, and the soft bounds are DAQP's soft constraints (one implicit slack per
row with cost ``penalty * s + penalty_quadratic * s^2``, as the explicit slacks of the OSQP
formulations). The active set of the previous solution, shifted by the elapsed samples, warm
starts the next solve, so a typical sample needs a handful of active-set changes.

Why DAQP and not OSQP here: with the deflection bounds active during a transient, OSQP's ADMM
needs hundreds of iterations on the condensed QP (its Hessian has condition numbers ~1e5) and
stops at its tolerance 0.03-0.4 N m away from the optimum; DAQP solves it exactly in tens of
microseconds (``benchmarks/bench_mpc.py``).
"""

from __future__ import annotations

import numpy as np

from flexcontrol.mpc.condensed import CondensedQP

__all__ = ["DenseQP"]

_SOFT, _ACTIVE, _LOWER = 8, 1, 2
_BIG = 1e30


class _Info:
    """OSQP-like result info (status, iterations, run time, objective)."""

    def __init__(self, status, status_val, it, run_time, obj):
        self.status, self.status_val, self.iter, self.run_time, self.obj_val = status, status_val, it, run_time, obj


class _Result:
    def __init__(self, x, y, info):
        self.x, self.y, self.info = x, y, info


_EXIT = {1: "solved", 2: "solved (soft constraints violated)", -1: "infeasible", -2: "cycling",
         -3: "unbounded", -4: "iteration limit", -5: "non-convex", -6: "initial point infeasible"}


class DenseQP(CondensedQP):
    """The condensed QP on DAQP (see the module notes); the interface of :class:`CondensedQP`."""

    def _make_solver(self):
        import daqp

        self.solver = daqp.Model()
        st = self.settings
        self._iter_limit = int(st.max_iter)
        self._time_limit = 0.0 if st.time_limit is None else float(st.time_limit)

    def _layout_rows(self):
        N, nu, nv = self.N, self.nu, self.nv
        self.nvar, self.ns = nv, 0
        self.slack_of = {}
        self.groups, self.row_of = [(0, nu)], {"torque": 0}
        rows = nv
        if self.dmax is not None:
            self.groups.append((rows, nu))
            self.row_of["torque_rate"] = rows
            rows += nv
        sense = [np.zeros(rows, dtype=np.int32)]
        for nm, _, _, soft, C in self.bounds:
            m = C.shape[0]
            self.groups.append((rows, m))
            self.row_of[nm] = rows
            sense.append(np.full(m * N, _SOFT if soft else 0, dtype=np.int32))
            rows += m * N
        self.nrows = rows
        self.sense0 = np.concatenate(sense)
        self.Lx = np.zeros((rows, self.nx))
        self._sense = self.sense0.copy()
        self._warm_sense = None

    def _constraint_matrix(self, G):
        N, nv = self.N, self.nv
        Ag = np.zeros((self.nrows - nv, nv))
        if self.dmax is not None:
            r0 = self.row_of["torque_rate"] - nv
            Ag[r0:r0 + nv] = self.D
        for nm, _, _, _, C in self.bounds:
            r0, m = self.row_of[nm], C.shape[0]
            Ag[r0 - nv:r0 - nv + m * N] = (C @ G[1:]).reshape(m * N, nv)
            self.Lx[r0:r0 + m * N] = (C @ self.Phi[1:]).reshape(m * N, self.nx)
        return Ag

    def _load(self, Hfull, Amat):
        H = Hfull[:self.nv, :self.nv]
        self._H, self._Ag = H, Amat
        if self._loaded:
            self.solver.update(H=H, A=Amat)

    def prepare(self, u_prev, zref, xref, uref) -> None:
        """As :meth:`CondensedQP.prepare`, with DAQP's row layout (soft rows are single rows)."""
        N, nv = self.N, self.nv
        ubar = self.ubar
        d0 = np.diff(np.vstack([np.asarray(u_prev, float)[None], ubar]), axis=0).ravel()
        ez = self.zc - zref[1:N]
        q = (self.Fz2 @ ez.ravel() + self.FN @ (self.xN - xref[N])
             + self.Fu @ (ubar - uref).ravel() + self.Fd @ d0)
        lo = np.full(self.nrows, -_BIG)
        hi = np.full(self.nrows, _BIG)
        if self.umax is not None:
            lo[:nv] = (-self.umax[None] - ubar).ravel()
            hi[:nv] = (self.umax[None] - ubar).ravel()
        if self.dmax is not None:
            r0 = self.row_of["torque_rate"]
            lo[r0:r0 + nv] = np.tile(-self.dmax, N) - d0
            hi[r0:r0 + nv] = np.tile(self.dmax, N) - d0
        Xf = self.xbar[1:] + self.cv[1:]
        for nm, blo, bhi, _, C in self.bounds:
            r0, m = self.row_of[nm], C.shape[0]
            v0 = Xf @ C.T
            lo[r0:r0 + m * N] = np.maximum((blo[None] - v0).ravel(), -_BIG)
            hi[r0:r0 + m * N] = np.minimum((bhi[None] - v0).ravel(), _BIG)
        self._q0, self._lo0, self._hi0 = q, lo, hi

    def feedback(self, dx0, warm_x=None, warm_y=None):
        """Solve the prepared QP for ``dx0``; ``warm_y`` (multipliers) sets the initial active set."""
        q = self._q0 + self.Fx @ dx0
        shift = self.Lx @ dx0
        lo, hi = self._lo0 - shift, self._hi0 - shift
        sense = self.sense0.copy()
        if warm_y is not None:
            act = warm_y != 0.0
            sense[act] |= _ACTIVE
            sense[warm_y < 0.0] |= _LOWER
        if not self._loaded:
            if not (np.all(np.isfinite(self._H)) and np.all(np.isfinite(self._Ag))):
                return _Result(np.full(self.nvar, np.nan), np.zeros(self.nrows),
                               _Info("non-finite QP data", -100, 0, 0.0, np.nan))
            self.solver.setup(self._H, q, self._Ag, hi, lo, sense)
            c = self.problem.constraints
            n = self.nrows
            self.solver.soft_weights(rho_l=np.full(n, 0.5 / c.penalty_quadratic if c.penalty_quadratic else 1e6),
                                     rho_u=np.full(n, 0.5 / c.penalty_quadratic if c.penalty_quadratic else 1e6),
                                     w_l=np.full(n, c.penalty), w_u=np.full(n, c.penalty))
            self.solver.settings = {"iter_limit": self._iter_limit, "time_limit": self._time_limit}
            self._loaded = True
            self.setup_count += 1
        else:
            self.solver.update(f=q, bupper=hi, blower=lo, sense=sense)
        x, fval, flag, info = self.solver.solve()
        ok = flag > 0
        return _Result(np.asarray(x, float), np.asarray(info["lam"], float),
                       _Info(_EXIT.get(int(flag), f"exit flag {flag}"), int(flag), int(info["iterations"]),
                             float(info["solve_time"]), float(fval) if ok else np.nan))

    def restart(self) -> None:
        """Nothing to forget: every solve starts from the active set it is given."""

    def accepted(self, res) -> bool:
        return res.info.status_val > 0 and bool(np.all(np.isfinite(res.x)))
