"""Retiming of a tip path: the planner may shift the timing along the path's trace.

A rest-to-rest move is specified by where the tip goes and how long it takes; the timing law
in between is a choice. For a fast move of a flexible arm the exact inverse of a fixed timing
law can be out of reach of any smooth torque (the tip's decoupling matrix ``J B^-1 Q`` loses
rank whenever the first link's deflection passes through zero, see
:func:`flexcontrol.planning.inversion.plan_inversion`), while a slightly different timing along
the same trace is not. :class:`TimeWarp` lets the planner choose the timing

    ``p(t) = path(tau(t))``,  ``tau(t) = t + Delta(t)``,  ``Delta = sum_j c_j b_j(t)``,

with ``b_j`` quintic B-splines on ``[0, T]`` whose value and first three derivatives vanish at
both ends. The tip therefore stays on the path's trace, starts and ends at the same times and
at rest, with velocity, acceleration and jerk still zero at both ends; ``tau`` must stay
increasing (``tau' >= min_rate``, an inequality the planner keeps as an exact penalty).

Examples
--------
>>> import numpy as np
>>> from flexcontrol.planning.paths import line
>>> path = line((0.5, 0.5), (0.1, 0.6), 1.5)
>>> w = TimeWarp(path, np.linspace(-0.1, 1.7, 1801))
>>> p, v, shift = w.reference(np.zeros(w.n))
>>> bool(np.allclose(p, path.position(w.t_move))), float(np.max(np.abs(shift)))
(True, 0.0)
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["TimeWarp"]


class TimeWarp:
    """Timing of ``path`` at the samples ``t`` (s, from the move start) as a function of the
    warp coefficients (see the module docstring).

    Parameters
    ----------
    path : TipPath
    t : ndarray (n,)
        Sample times relative to the move start, s (samples outside ``[0, T]`` are not shifted).
    spacing : float
        Knot spacing of the warp, s (at least four intervals over the move).
    min_rate : float
        Smallest accepted ``tau'`` (dimensionless).
    """

    def __init__(self, path, t, spacing: float = 0.1, min_rate: float = 0.2):
        from scipy.interpolate import BSpline

        T = float(path.duration)
        self.path, self.min_rate = path, float(min_rate)
        self.t_move = np.asarray(t, dtype=float)
        m = max(4, int(np.ceil(T / spacing)))
        knots = np.concatenate([[0.0] * 5, np.linspace(0.0, T, m + 1), [T] * 5])
        inside = (self.t_move > 0.0) & (self.t_move < T)
        tc = np.clip(self.t_move, 0.0, T)
        full = BSpline.design_matrix(tc, knots, 5).tocsc()[:, 4:-4]
        mask = sp.diags(inside.astype(float))
        self.basis = (mask @ full).tocsr()
        self.basis.eliminate_zeros()
        # derivative basis d/dt b_j (for tau' = 1 + B1 c)
        n_all = len(knots) - 6
        cols = []
        for j in range(4, n_all - 4):
            c = np.zeros(n_all)
            c[j] = 1.0
            cols.append(BSpline(knots, c, 5).derivative()(tc) * inside)
        self.rate_basis = sp.csr_matrix(np.array(cols).T)
        self.n = self.basis.shape[1]

    def shift(self, c) -> np.ndarray:
        """Time shift ``Delta`` at the samples, s."""
        return self.basis @ np.asarray(c, dtype=float)

    def rate(self, c) -> np.ndarray:
        """``tau'`` at the samples (1 where the timing is unchanged)."""
        return 1.0 + self.rate_basis @ np.asarray(c, dtype=float)

    def reference(self, c):
        """Tip reference (n, 2) m, its velocity along the original timing at ``tau`` (n, 2) m/s
        (so ``d p / d c_j = v * b_j``), and the shift (n,) s."""
        d = self.shift(c)
        p, v, _ = self.path.evaluate(self.t_move + d)
        return p, v, d
