"""Performance verdicts (flexcontrol.design.verdicts): each rule on signals whose answer is known."""

import math

import numpy as np
import pytest

from flexcontrol.design import PerformanceRules, performance_verdict, torque_chatter
from flexcontrol.design.verdicts import AT_LIMIT

LIM = (2.0, 1.0)
T = np.arange(0.0, 4.0, 1e-3)   # 1 kHz samples over 4 s


def test_no_limit_reached_is_no_chatter():
    u = np.column_stack([0.5 * np.sin(3 * T), 0.2 * np.cos(5 * T)])
    assert torque_chatter(T, u, LIM, after=2.0) == {"at_limit_fraction_after": 0.0, "limit_switches_per_s": 0.0}
    assert torque_chatter(T, u, None) == {"at_limit_fraction_after": 0.0, "limit_switches_per_s": 0.0}


def test_one_bang_bang_move_is_not_chattering():
    # +limit for 1 s, -limit for 1 s, then zero: one switch in 4 s, nothing at a limit after 2 s
    u = np.zeros((len(T), 2))
    u[T < 1.0, 0], u[(T >= 1.0) & (T < 2.0), 0] = LIM[0], -LIM[0]
    c = torque_chatter(T, u, LIM, after=2.0)
    assert c["at_limit_fraction_after"] == 0.0
    assert c["limit_switches_per_s"] == pytest.approx(1 / T[-1], rel=1e-12)
    assert performance_verdict(c, PerformanceRules()) == (True, [])


def test_switching_between_the_limits_is_counted_exactly():
    # a square wave of 5 Hz on joint 2: 2 switches per period, 10 per second (+-1 sample at the ends)
    u = np.column_stack([np.zeros_like(T), np.where(np.sin(2 * np.pi * 5 * T + 0.1) > 0, LIM[1], -LIM[1])])
    c = torque_chatter(T, u, LIM, after=3.0)
    assert abs(c["limit_switches_per_s"] * T[-1] - 40) <= 1
    assert c["at_limit_fraction_after"] == 1.0
    ok, reasons = performance_verdict(c, PerformanceRules())
    assert not ok and len(reasons) == 2 and all(r.startswith("chattering") for r in reasons)


def test_at_limit_threshold():
    # exactly at AT_LIMIT of the limit counts, just below does not
    u = np.zeros((len(T), 2))
    u[:, 0] = AT_LIMIT * LIM[0]
    assert torque_chatter(T, u, LIM, after=0.0)["at_limit_fraction_after"] == 1.0
    u[:, 0] = 0.99 * AT_LIMIT * LIM[0]
    assert torque_chatter(T, u, LIM, after=0.0)["at_limit_fraction_after"] == 0.0


@pytest.mark.parametrize("metrics, rule", [
    ({"tip_rms_move_m": 0.02}, "tracking"),
    ({"residual_vibration_m": 0.011}, "residual vibration"),
    ({"settling_time_s": math.inf}, "settling"),
    ({"energy_j": 3.1, "energy_reference_j": 0.3}, "energy"),
    ({"step_time_p99_s": 0.012, "period_s": 0.01}, "real time"),
])
def test_each_rule_fails_alone(metrics, rule):
    rules = PerformanceRules(max_tip_rms_m=0.01, max_residual_m=0.01)
    ok, reasons = performance_verdict(metrics, rules)
    assert not ok and len(reasons) == 1 and reasons[0].startswith(rule)


def test_values_at_the_thresholds_pass_and_missing_values_are_not_judged():
    rules = PerformanceRules(max_tip_rms_m=0.01, max_residual_m=0.01)
    at = {"tip_rms_move_m": 0.01, "residual_vibration_m": 0.01, "settling_time_s": 0.5, "energy_j": 3.0,
          "energy_reference_j": 0.3, "step_time_p99_s": 0.01, "period_s": 0.01,
          "at_limit_fraction_after": 0.05, "limit_switches_per_s": 2.0}
    assert performance_verdict(at, rules) == (True, [])
    assert performance_verdict({"tip_rms_move_m": math.nan}, rules) == (True, [])
    # the real-time rule can be left out (a measurement of the machine, not of the loop)
    from dataclasses import replace
    slow = {"step_time_p99_s": 1.0, "period_s": 0.01}
    assert performance_verdict(slow, replace(rules, realtime=False)) == (True, [])


def test_rules_table_names_every_threshold():
    rows = dict(PerformanceRules(max_tip_rms_m=0.01, max_residual_m=0.005).table_rows())
    assert rows["tracking"] == "RMS tip error during the move <= 10 mm"
    assert rows["residual vibration"] == "largest tip error after the move <= 5 mm"
    assert "5 %" in rows["chattering"] and "2 switches" in rows["chattering"]
    assert set(rows) == {"tracking", "residual vibration", "settling", "chattering", "energy", "real time"}
