"""Validation helpers of the MPC value objects (each error names the field, the value and the reason)."""

from __future__ import annotations

import math

import numpy as np

from flexcontrol.errors import InputError

def _positive(name, v, *, integer=False):
    if integer:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
            raise InputError(name, v, "must be an integer > 0")
        return int(v)
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not math.isfinite(v) or v <= 0:
        raise InputError(name, v, "must be a finite number > 0")
    return float(v)


def _matrix(name, W, n, *, definite: bool) -> np.ndarray:
    """A symmetric PSD (or PD) weight from a scalar, n diagonal entries or an n x n matrix."""
    try:
        M = np.array(W, dtype=float)
    except (TypeError, ValueError):
        raise InputError(name, W, f"must be a number, {n} diagonal weights or a {n} x {n} matrix") from None
    if M.ndim == 0:
        M = np.eye(n) * float(M)
    elif M.ndim == 1 and M.shape == (n,):
        M = np.diag(M)
    if M.shape != (n, n):
        raise InputError(name, W if M.size < 20 else M.shape, f"must be a number, {n} diagonal weights or a {n} x {n} matrix")
    if not np.all(np.isfinite(M)):
        raise InputError(name, W, "must be finite")
    scale = max(1.0, float(np.max(np.abs(M))))
    if not np.allclose(M, M.T, rtol=0.0, atol=1e-12 * scale):
        raise InputError(name, M.tolist(), "must be symmetric")
    M = 0.5 * (M + M.T)
    ev = np.linalg.eigvalsh(M)
    tol = 1e-12 * scale
    if definite and ev.min() <= tol:
        raise InputError(name, M.tolist(), "must be positive definite")
    if ev.min() < -tol:
        raise InputError(name, M.tolist(), "must be positive semidefinite")
    M.setflags(write=False)
    return M


def _pair_or_none(name, v, *, positive=True):
    if v is None:
        return None
    try:
        a = np.broadcast_to(np.asarray(v, dtype=float), (2,))
    except (TypeError, ValueError):
        raise InputError(name, v, "must be one or two numbers") from None
    if not np.all(np.isfinite(a)) or (positive and np.any(a <= 0)):
        raise InputError(name, v, "must be finite numbers > 0")
    return (float(a[0]), float(a[1]))


def _range_or_none(name, v):
    if v is None:
        return None
    try:
        a = np.asarray(v, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(name, v, "must be a range (min, max) in rad") from None
    if a.shape != (2,) or np.any(np.isnan(a)) or not a[0] < a[1]:
        raise InputError(name, v, "must be a range (min, max) with min < max, rad")
    return (float(a[0]), float(a[1]))
