"""Settings of the OSQP solver used by the MPC controllers."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from flexcontrol.errors import InputError
from flexcontrol.mpc._checks import _positive

__all__ = ["OSQPSettings"]


@dataclass(frozen=True)
class OSQPSettings:
    """OSQP settings with real-time defaults (see the OSQP documentation for each).

    ``time_limit`` is in s (None: no limit). ``polishing`` refines the active set after convergence.

    Examples
    --------
    >>> OSQPSettings(max_iter=50).as_dict()["max_iter"]
    50
    """

    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    max_iter: int = 4000
    polishing: bool = False
    time_limit: float | None = None
    check_termination: int = 5
    adaptive_rho: bool = True
    rho: float = 0.1
    scaling: int = 10

    def __post_init__(self):
        for nm in ("eps_abs", "eps_rel"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InputError(f"osqp.{nm}", v, "must be a finite tolerance >= 0")
        _positive("osqp.max_iter", self.max_iter, integer=True)
        _positive("osqp.rho", self.rho)
        if self.time_limit is not None:
            _positive("osqp.time_limit", self.time_limit)
        if isinstance(self.check_termination, bool) or not isinstance(self.check_termination, int) or self.check_termination < 0:
            raise InputError("osqp.check_termination", self.check_termination, "must be an integer >= 0")

    def as_dict(self) -> dict:
        """The settings as OSQP's keyword arguments (``time_limit`` None is left out: no limit)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        if d["time_limit"] is None:
            del d["time_limit"]
        else:
            d["time_limit"] = float(d["time_limit"])
        return d
