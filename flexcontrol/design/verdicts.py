"""Performance verdicts: whether a completed run performed, with the rules written down.

A simulation's *status* says whether a run completed (``success``, ``model-invalid``, ...). A
run that completed may still be useless: a tracker 144 mm off its path, a loop that chatters
between the torque limits for the whole run, a controller whose step takes longer than its
sample period. :func:`performance_verdict` judges a completed run against explicit
:class:`PerformanceRules` and returns every failed rule with its numbers, so that a study can
report a verdict separate from the status and print the thresholds beside it
(:meth:`PerformanceRules.table_rows`).

The rules and their reasons:

* **tracking**: RMS tip error during the move at most ``max_tip_rms_m`` (None: not judged);
* **residual vibration**: largest tip error after the move at most ``max_residual_m``;
* **settling**: the tip inside its settling band before the end of the run (when the run
  reports a settling time);
* **chattering**: a torque at its limit (within :data:`AT_LIMIT` of it) during more than
  ``max_at_limit_fraction`` of the samples after the move, or switching between opposite limits
  more often than ``max_limit_switches_per_s`` over the run. A time-optimal move may switch a
  few times; a settled loop should not sit at a limit;
* **energy**: actuator work at most ``max_energy_ratio`` times a reference (the feedforward
  plan's own work, when the study has one);
* **real time**: the 99th-percentile wall time of one controller step at most the sample period
  (measured in this process: a controller slower than its period cannot run on the arm as
  simulated).

Examples
--------
>>> import numpy as np
>>> t = np.arange(0.0, 2.0, 1e-3)
>>> u = np.column_stack([np.where(np.sin(40 * t) > 0, 2.0, -2.0), np.zeros_like(t)])
>>> c = torque_chatter(t, u, (2.0, 1.0), after=1.0)
>>> round(c["limit_switches_per_s"], 1), c["at_limit_fraction_after"]
(13.0, 1.0)
>>> ok, reasons = performance_verdict(c, PerformanceRules())
>>> ok, reasons[0]
(False, 'chattering: a torque at its limit during 100 % of the samples after the move (> 5 %)')
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["AT_LIMIT", "PerformanceRules", "torque_chatter", "performance_verdict"]

#: A torque counts as at its limit at or above this fraction of the limit: the simulator clips
#: exactly at the limit; 0.5 % also covers a controller that clips itself at a rounded limit.
AT_LIMIT = 0.995


@dataclass(frozen=True)
class PerformanceRules:
    """Thresholds of :func:`performance_verdict` (SI units; None: rule not judged).

    Parameters
    ----------
    max_tip_rms_m : float or None
        Largest RMS tip error during the move, m.
    max_residual_m : float or None
        Largest tip error after the move (residual vibration), m.
    max_at_limit_fraction : float
        Largest fraction of the samples after the move with a torque at its limit.
    max_limit_switches_per_s : float
        Largest rate of switches between opposite torque limits over the run, 1/s.
    max_energy_ratio : float or None
        Largest actuator work relative to the reference work given with the metrics.
    realtime : bool
        Judge the 99th-percentile step time against the sample period.
    """

    max_tip_rms_m: float | None = None
    max_residual_m: float | None = None
    max_at_limit_fraction: float = 0.05
    max_limit_switches_per_s: float = 2.0
    max_energy_ratio: float | None = 10.0
    realtime: bool = True

    def table_rows(self) -> list[list[str]]:
        """``[rule, threshold]`` rows for a report table."""
        rows = []
        if self.max_tip_rms_m is not None:
            rows.append(["tracking", f"RMS tip error during the move <= {1e3 * self.max_tip_rms_m:g} mm"])
        if self.max_residual_m is not None:
            rows.append(["residual vibration", f"largest tip error after the move <= {1e3 * self.max_residual_m:g} mm"])
        rows.append(["settling", "tip inside its settling band before the end of the run"])
        rows.append(["chattering", f"torque at its limit (>= {100 * AT_LIMIT:g} %) in <= "
                                   f"{100 * self.max_at_limit_fraction:g} % of the samples after the move, and <= "
                                   f"{self.max_limit_switches_per_s:g} switches between opposite limits per second"])
        if self.max_energy_ratio is not None:
            rows.append(["energy", f"actuator work <= {self.max_energy_ratio:g} times the feedforward plan's work"])
        if self.realtime:
            rows.append(["real time", "99th-percentile controller step time <= the sample period"])
        return rows


def torque_chatter(t, u, limit, *, after: float | None = None) -> dict:
    """Saturation and limit-to-limit switching of the applied torques.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times, s.
    u : array_like, shape (n, 2) or (n - 1, 2)
        Applied torques, N m (held over each sample).
    limit : (float, float) or None
        Torque limits, N m (None: no limit, nothing is at a limit).
    after : float, optional
        Start of the window for ``at_limit_fraction_after`` (the end of the move), s; default
        the whole run.

    Returns
    -------
    dict
        ``at_limit_fraction_after`` (fraction of samples after ``after`` with either torque at
        its limit) and ``limit_switches_per_s`` (switches between opposite limits of either
        joint, per second of the run).
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float).reshape(-1, 2)
    n = min(len(t), len(u))
    t, u = t[:n], u[:n]
    if limit is None or n == 0:
        return {"at_limit_fraction_after": 0.0, "limit_switches_per_s": 0.0}
    lim = np.asarray(limit, dtype=float)
    sat = np.abs(u) >= AT_LIMIT * lim                # (n, 2)
    sign = np.where(sat, np.sign(u), 0.0)
    switches = 0
    for j in range(2):
        s = sign[:, j][sign[:, j] != 0]
        switches += int(np.count_nonzero(s[1:] != s[:-1]))
    span = float(t[-1] - t[0]) if n > 1 else 0.0
    win = t >= (t[0] if after is None else float(after))
    frac = float(np.mean(np.any(sat[win], axis=1))) if np.any(win) else 0.0
    return {"at_limit_fraction_after": frac, "limit_switches_per_s": switches / span if span > 0 else 0.0}


def performance_verdict(metrics: dict, rules: PerformanceRules) -> tuple[bool, list[str]]:
    """Whether a completed run performed: ``(passed, reasons)`` with every failed rule.

    ``metrics`` may hold (keys absent or NaN are not judged): ``tip_rms_move_m``,
    ``residual_vibration_m``, ``settling_time_s`` (inf: not settled), ``at_limit_fraction_after``,
    ``limit_switches_per_s``, ``energy_j`` with ``energy_reference_j``, ``step_time_p99_s``
    with ``period_s``.
    """
    def val(key):
        v = metrics.get(key)
        return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)

    bad = []
    v = val("tip_rms_move_m")
    if rules.max_tip_rms_m is not None and v is not None and v > rules.max_tip_rms_m:
        bad.append(f"tracking: RMS tip error {1e3 * v:.3g} mm during the move (> {1e3 * rules.max_tip_rms_m:g} mm)")
    v = val("residual_vibration_m")
    if rules.max_residual_m is not None and v is not None and v > rules.max_residual_m:
        bad.append(f"residual vibration: tip error up to {1e3 * v:.3g} mm after the move (> {1e3 * rules.max_residual_m:g} mm)")
    v = val("settling_time_s")
    if v is not None and math.isinf(v):
        bad.append("settling: the tip does not settle before the end of the run")
    v = val("at_limit_fraction_after")
    if v is not None and v > rules.max_at_limit_fraction:
        bad.append(f"chattering: a torque at its limit during {100 * v:.3g} % of the samples after the move "
                   f"(> {100 * rules.max_at_limit_fraction:g} %)")
    v = val("limit_switches_per_s")
    if v is not None and v > rules.max_limit_switches_per_s:
        bad.append(f"chattering: {v:.3g} switches between opposite torque limits per second "
                   f"(> {rules.max_limit_switches_per_s:g})")
    e, ref = val("energy_j"), val("energy_reference_j")
    if rules.max_energy_ratio is not None and e is not None and ref is not None and ref > 0 \
            and e > rules.max_energy_ratio * ref:
        bad.append(f"energy: actuator work {e:.3g} J, {e / ref:.3g} times the plan's {ref:.3g} J "
                   f"(> {rules.max_energy_ratio:g} times)")
    p99, period = val("step_time_p99_s"), val("period_s")
    if rules.realtime and p99 is not None and period is not None and p99 > period:
        bad.append(f"real time: 99th-percentile step {1e3 * p99:.3g} ms > the {1e3 * period:.3g} ms period")
    return not bad, bad
