"""The weights of the MPC's stage cost (a value object), and the stage weight matrix they make.

Examples
--------
>>> MPCWeights(output=(100.0, 50.0)).output.diagonal().tolist()
[100.0, 50.0]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.mpc._checks import _matrix

__all__ = ["MPCWeights"]


@dataclass(frozen=True)
class MPCWeights:
    """Weights of the stage cost (all per second of the manoeuvre).

    Parameters
    ----------
    output : float, 2 values or 2 x 2 matrix
        Weight of the output error: 1/(rad^2 s) for joints, 1/(m^2 s) for the tip.
    deflection : float or nq - 2 values
        Diagonal weight of the modal deflections delta_ij, 1/(m^2 s).
    rates : float or nq values
        Diagonal weight of the joint rates (s/rad^2) and deflection rates (s/m^2).
    torque : float, 2 values or 2 x 2 matrix
        Torque weight R, 1/((N m)^2 s); positive definite.
    torque_rate : float, 2 values or 2 x 2 matrix
        Torque-rate weight S, s/(N m)^2 (applied to ``(u_k - u_(k-1)) / dt``).
    state : 2 nq x 2 nq matrix, optional
        Full weight W of the cost outputs ``z = (y, delta, qd)`` (symmetric PSD, units of the
        three groups above); when given it replaces ``output``, ``deflection`` and ``rates``
        (e.g. an LQR state weight, :func:`~flexcontrol.mpc.defaults.lqr_defaults`).

    Examples
    --------
    >>> MPCWeights(output=(100.0, 50.0)).output.diagonal().tolist()
    [100.0, 50.0]
    """

    output: Any = 1000.0
    deflection: Any = 1000.0
    rates: Any = 1.0
    torque: Any = 1.0
    torque_rate: Any = 1e-5
    state: Any = None

    def __post_init__(self):
        if self.state is not None:
            n = np.shape(self.state)[0] if np.ndim(self.state) == 2 else -1
            if n < 4:
                raise InputError("weights.state", np.shape(self.state), "must be a square 2 nq x 2 nq matrix")
            W = _matrix("weights.state", self.state, n, definite=False)
            W.setflags(write=False)
            object.__setattr__(self, "state", W)
        object.__setattr__(self, "output", _matrix("weights.output", self.output, 2, definite=False))
        for nm in ("deflection", "rates"):
            v = getattr(self, nm)
            try:
                r = np.atleast_1d(np.array(v, dtype=float))
            except (TypeError, ValueError):
                raise InputError(f"weights.{nm}", v, "must be finite diagonal weights >= 0") from None
            if r.ndim == 2:
                r = _matrix(f"weights.{nm}", r, r.shape[0], definite=False)
                if np.any(r != np.diag(r.diagonal())):
                    raise InputError(f"weights.{nm}", v, "must be diagonal (give the diagonal entries)")
                r = r.diagonal().copy()
            if r.ndim != 1 or not np.all(np.isfinite(r)) or np.any(r < 0):
                raise InputError(f"weights.{nm}", v, "must be finite diagonal weights >= 0")
            r.setflags(write=False)
            object.__setattr__(self, nm, r)
        object.__setattr__(self, "torque", _matrix("weights.torque", self.torque, 2, definite=True))
        object.__setattr__(self, "torque_rate", _matrix("weights.torque_rate", self.torque_rate, 2, definite=False))


def _stage_weight(w: MPCWeights) -> np.ndarray:
    """W of the cost outputs: ``w.state``, else blkdiag(output, diag(deflection), diag(rates))."""
    from scipy.linalg import block_diag

    if w.state is not None:
        return np.array(w.state)
    return block_diag(w.output, np.diag(w.deflection), np.diag(w.rates))
