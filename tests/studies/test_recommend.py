"""The recommendation rule: nominal pass and real time, weighed by the Monte Carlo's settled fraction."""

from __future__ import annotations

import math

import pytest
from scipy.stats import binomtest

from flexcontrol.studies.recommend import MIN_SETTLED_LOWER, recommend, recommendation_results, wilson_interval


@pytest.mark.parametrize("k, n", [(0, 10), (3, 10), (10, 10), (95, 100), (180, 200), (999, 1000)])
def test_wilson_interval_is_scipys(k, n):
    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(ref.low, abs=1e-12) and hi == pytest.approx(ref.high, abs=1e-12)   # same formula


def _metrics(rows):
    """Controller-comparison and Monte Carlo metrics from ``(label, passed, settle, real_time, settled, runs)``."""
    cc, mc = {"large_passed": 0}, {}
    for label, passed, settle, rt, k, n in rows:
        s = label.lower().replace(" ", "_")
        cc.update({f"large_{s}_passed": int(passed), f"large_{s}_tip_settling_time_s": settle,
                   f"{s}_period_s": 1e-3, f"{s}_real_time": int(rt)})
        if n:
            mc.update({f"{s}_runs": n, f"{s}_settled_runs": k})
    return cc, mc


def test_the_fastest_nominal_controller_is_skipped_when_its_monte_carlo_is_weak():
    rows = [("A", True, 1.0, True, 150, 200), ("B", True, 1.5, True, 200, 200), ("C", True, 1.2, False, 200, 200),
            ("D", False, 0.9, True, 200, 200), ("E", True, 1.1, True, 0, 0)]
    cc, mc = _metrics(rows)
    best, text, table = recommend([r[0] for r in rows], "large", cc, mc)
    assert best["label"] == "B" and "use B" in text
    why = {r["label"]: r["reasons"] for r in table}
    assert why["A"] == [f"Monte Carlo lower bound {100 * wilson_interval(150, 200)[0]:.3g} % < {100 * MIN_SETTLED_LOWER:g} %"]
    assert why["C"] == ["p99 step time exceeds its period"]
    assert why["D"] == ["does not pass on the plant"]
    assert why["E"] == ["not in the Monte Carlo"]


def test_a_tie_within_a_sample_period_recommends_none():
    rows = [("A", True, 1.0, True, 200, 200), ("B", True, 1.0005, True, 200, 200)]
    best, text, _ = recommend(["A", "B"], "large", *_metrics(rows))
    assert best is None and "tie" in text


def test_the_report_record_cites_its_tables():
    rows = [("A", True, 1.0, True, 200, 200), ("B", True, 1.5, True, 100, 200)]
    cc, mc = _metrics(rows)
    results = {"controller-comparison": {"metrics": cc, "quick": False},
               "robustness": {"metrics": mc, "quick": False,
                              "tables": [{"id": "outcomes", "rows": [["A", 200], ["B", 200]]}]}}
    rec = recommendation_results(results)
    ids = {t["id"] for t in rec["tables"]}
    assert rec["findings"][0]["refs"][0] in ids and rec["findings"][0]["text"].startswith("On the large manoeuvre use A")
    assert recommendation_results({"robustness": results["robustness"]}) is None
    assert not math.isnan(float(rec["tables"][0]["rows"][0][2]))
