"""Transmission zeros of the linearised arm (torque to tip, or any square output pair).

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.linear.zeros import tip_zeros
>>> tip_zeros(Arm.from_preset(), (0.0, 0.5)).minimum_phase
False
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.linear.system import linearize_matrices
from flexcontrol.model.arm import Arm

__all__ = ["ZerosResult", "invariant_zeros", "tip_zeros"]

def invariant_zeros(A, B, C, D) -> np.ndarray:
    """Finite invariant zeros of a square system from the Rosenbrock pencil (1/s).

    The zeros are the finite generalised eigenvalues ``s`` of
    ``[[A, B], [C, D]] v = s [[I, 0], [0, 0]] v``.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [-2.0, -3.0]]); B = np.array([[0.0], [1.0]])
    >>> C = np.array([[-1.0, 1.0]]); D = np.zeros((1, 1))
    >>> invariant_zeros(A, B, C, D).round(6).tolist()   # numerator s - 1
    [1.0]
    """
    from scipy.linalg import eig

    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    n, m = B.shape
    p = C.shape[0]
    if p != m:
        raise InputError("C", C.shape, f"must give a square system ({m} outputs for {m} inputs)")
    M = np.block([[A, B], [C, D]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    w = eig(M, N, right=False, homogeneous_eigvals=True)
    alpha, beta = w
    scale = max(1.0, float(np.max(np.abs(A))))
    finite = np.abs(beta) > 1e-10 * np.abs(alpha) / scale
    z = alpha[finite] / beta[finite]
    z = z[np.abs(z) < 1e8 * scale]
    z = np.where(np.abs(z.imag) < 1e-9 * np.maximum(1.0, np.abs(z)), z.real + 0j, z)
    order = np.lexsort((z.imag, z.real))
    z = z[order]
    return z.real if np.all(z.imag == 0) else z


@dataclass(frozen=True, eq=False)
class ZerosResult:
    """Transmission zeros of a square channel of the linearised arm.

    Attributes
    ----------
    theta : ndarray, shape (2,)
        Configuration, rad.
    zeros : ndarray
        Finite transmission zeros, 1/s, sorted by real part.
    rhp : ndarray
        The right-half-plane zeros (real part > 0): non-minimum-phase behaviour.
    poles : ndarray
        Open-loop poles, 1/s.
    output : str
        The output group (``"tip"``).
    """

    theta: np.ndarray
    zeros: np.ndarray
    rhp: np.ndarray
    poles: np.ndarray
    output: str = "tip"

    @property
    def minimum_phase(self) -> bool:
        """False if any zero lies in the right half plane."""
        return self.rhp.size == 0


def tip_zeros(arm: Arm, theta=(0.0, 0.0), *, output: str = "tip") -> ZerosResult:
    """Transmission zeros from the joint torques to the tip position (x, y).

    Parameters
    ----------
    arm : Arm
        The arm.
    theta : array_like, shape (2,)
        Configuration at rest, rad.
    output : str
        A two-signal output group from :data:`OUTPUT_GROUPS` (default ``"tip"``; ``"joints"``
        gives the collocated, minimum-phase channel).

    Returns
    -------
    ZerosResult
        The invariant zeros of the square 2 x 2 system; those with positive real part make the
        tip channel non-minimum-phase (a torque step first moves the tip the wrong way).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> z = tip_zeros(Arm.from_preset(), (0.0, 0.5))
    >>> z.minimum_phase, bool(z.rhp.real.min() > 0)
    (False, True)
    """
    lm = linearize_matrices(arm, theta, outputs=(output,))
    z = invariant_zeros(lm.A, lm.B, lm.C, lm.D)
    rhp = z[np.real(z) > 1e-9 * max(1.0, float(np.max(np.abs(z), initial=1.0)))]
    poles = np.linalg.eigvals(lm.A)
    return ZerosResult(theta=lm.x[:2].copy(), zeros=z, rhp=rhp, poles=poles, output=output)
