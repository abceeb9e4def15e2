"""Resource budgets checked before work: a request that would exceed them is refused at once.

A simulation stores every output sample of the state, the torques and the derived series (tip
position, energy), so its memory grows with the number of samples; a request such as a duration
of 1e5 s at 1 ms, an output step of 1e-9 s or a controller rate of 1e9 Hz would exhaust the
machine long after it started. :func:`check_samples` estimates the memory of a request from its
sizes and raises a one-line :class:`~flexcontrol.errors.InputError` before anything is allocated.

The budget (bytes) is, first match wins:

1. the ``max_memory`` keyword of the call (e.g. ``simulate(..., max_memory=8 * 2**30)``);
2. the environment variable ``FLEXCONTROL_MAX_MEMORY``: bytes, optionally with a binary suffix
   ``K``, ``M``, ``G`` or ``T`` (``FLEXCONTROL_MAX_MEMORY=8G``);
3. :data:`DEFAULT_MAX_MEMORY`, 2 GiB.

Independently of memory, at most :data:`MAX_SAMPLES` output samples are accepted (the sample
loop's integer range).

Examples
--------
>>> simulation_bytes(1001, 12)
416416
>>> check_samples(1001, nx=12, max_memory=10**6)
1001
>>> check_samples(10**8 + 1, nx=12)
Traceback (most recent call last):
...
flexcontrol.errors.InputError: simulation needs 41.6 GB for 100000001 samples of 12 states, above the memory limit of 2.147 GB (set FLEXCONTROL_MAX_MEMORY or max_memory to allow more) (got 100000001)
"""

from __future__ import annotations

import math
import os
import re

from flexcontrol.errors import InputError

__all__ = ["DEFAULT_MAX_MEMORY", "MAX_SAMPLES", "ENV_MAX_MEMORY", "memory_budget", "simulation_bytes",
           "check_samples", "check_bytes"]

#: Default memory budget of one request, bytes (2 GiB).
DEFAULT_MAX_MEMORY = 2 * 1024 ** 3
#: Largest number of output samples of one simulation (the C driver counts samples in an int).
MAX_SAMPLES = 2 ** 31 - 2
#: Environment variable overriding :data:`DEFAULT_MAX_MEMORY`.
ENV_MAX_MEMORY = "FLEXCONTROL_MAX_MEMORY"

_SUFFIX = {"": 1, "K": 1024, "M": 1024 ** 2, "G": 1024 ** 3, "T": 1024 ** 4}


def memory_budget(max_memory: float | None = None) -> int:
    """The memory budget in bytes: ``max_memory``, else ``$FLEXCONTROL_MAX_MEMORY``, else 2 GiB.

    Examples
    --------
    >>> memory_budget(1e6)
    1000000
    """
    if max_memory is not None:
        if isinstance(max_memory, bool) or not isinstance(max_memory, (int, float)) or not (
                math.isfinite(max_memory) and max_memory > 0):
            raise InputError("max_memory", max_memory, "must be a finite number of bytes > 0")
        return int(max_memory)
    text = os.environ.get(ENV_MAX_MEMORY)
    if text is None:
        return DEFAULT_MAX_MEMORY
    m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]*)?(?:[eE][0-9]+)?)\s*([KMGT]?)(?:i?B)?\s*", text, flags=re.I)
    value = float(m.group(1)) * _SUFFIX[m.group(2).upper()] if m else 0.0
    if not (math.isfinite(value) and value > 0):
        raise InputError(ENV_MAX_MEMORY, text, "must be a number of bytes > 0, optionally with K, M, G or T")
    if value < 1024:
        # 0.5 is half a byte, not half a gigabyte: a budget below a kilobyte refuses every request
        raise InputError(ENV_MAX_MEMORY, text, "must be at least 1K bytes (a unit is K, M, G or T, as in 0.5G)")
    return int(value)


def simulation_bytes(samples: int, nx: int) -> int:
    """Estimated peak memory of a simulation with ``samples`` output samples of ``nx`` states, bytes.

    Per sample, 8-byte floats: the time grid, the state, the applied and open-loop torques in the
    engine (1 + nx + 2 + 2), the trajectory's copy of them with tip position and energy
    (nx + 6), and one state-sized temporary of the derived series (nx): ``8 (3 nx + 11)``,
    rounded up to ``8 (3 nx + 16)`` for the per-call temporaries of the energy and tip series.
    """
    return int(samples) * 8 * (3 * int(nx) + 16)


def _human(nbytes: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if nbytes >= size:
            return f"{nbytes / size:.4g} {unit}"
    return f"{nbytes:.0f} B"


def check_bytes(nbytes: float, *, what: str, detail: str, value, max_memory: float | None = None) -> int:
    """Raise a one-line InputError if ``nbytes`` exceeds the budget; return the budget.

    ``what`` names the request (``"simulation"``, ``"plan"``, ``"mpc horizon"``), ``detail``
    its sizes in words, ``value`` the offending input shown as ``(got ...)``.
    """
    budget = memory_budget(max_memory)
    if not nbytes <= budget:
        raise InputError(what, value, f"needs {_human(nbytes)} for {detail}, above the memory limit of "
                                      f"{_human(budget)} (set {ENV_MAX_MEMORY} or max_memory to allow more)")
    return budget


def check_samples(samples: float, *, nx: int, max_memory: float | None = None, cause: str = "") -> int:
    """``samples`` as an int if a simulation of that many output samples of ``nx`` states fits
    the budgets (:data:`MAX_SAMPLES`, memory), else a one-line InputError naming the sizes
    (``cause``, e.g. ``"duration 1e5 s at 1 ms"``, is added to the message)."""
    if not (math.isfinite(samples) and samples <= MAX_SAMPLES):
        raise InputError("simulation", samples, f"needs more than {MAX_SAMPLES} output samples{cause} "
                                                "(reduce the duration or the rate, or raise the step)")
    n = int(samples)
    check_bytes(simulation_bytes(n, nx), what="simulation", detail=f"{n} samples{cause} of {nx} states", value=n,
                max_memory=max_memory)
    return n
