"""Validation helpers shared by every layer: one-line errors naming field, value and reason.

Examples
--------
>>> positive("duration", 2)
2.0
>>> positive("duration", -1)
Traceback (most recent call last):
...
flexcontrol.errors.InputError: duration must be a finite number > 0 (got -1)
"""

from __future__ import annotations

import math

import numpy as np

from flexcontrol.errors import InputError

__all__ = ["number", "positive", "nonnegative", "integer", "finite_vector"]


def _is_number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))


def number(name: str, value, *, error=InputError) -> float:
    """``value`` as a float if it is a finite real number (not a bool)."""
    if not _is_number(value):
        raise error(name, value, "must be a number")
    if not math.isfinite(value):
        raise error(name, value, "must be finite")
    return float(value)


def positive(name: str, value, *, error=InputError, reason: str = "must be a finite number > 0") -> float:
    """``value`` as a float if it is a finite number > 0, else ``error(name, value, reason)``."""
    if not _is_number(value) or not math.isfinite(value) or value <= 0:
        raise error(name, value, reason)
    return float(value)


def nonnegative(name: str, value, *, error=InputError) -> float:
    """``value`` as a float if it is a finite number >= 0."""
    if not _is_number(value) or not math.isfinite(value) or value < 0:
        raise error(name, value, "must be a finite number >= 0")
    return float(value)


def integer(name: str, value, *, low: int = 1, high: int | None = None, error=InputError) -> int:
    """``value`` if it is an integer in ``[low, high]`` (``high`` None: no upper bound)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low or (
            high is not None and value > high):
        rng = f">= {low}" if high is None else f"between {low} and {high}"
        raise error(name, value, f"must be an integer {rng}")
    return int(value)


def finite_vector(name: str, value, n: int, *, error=InputError) -> np.ndarray:
    """``value`` as a float array of shape (n,) with finite entries (a copy)."""
    try:
        arr = np.array(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise error(name, value, f"must be {n} finite numbers") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise error(name, arr.tolist() if arr.size < 20 else arr.shape, f"must be {n} finite numbers")
    return arr
