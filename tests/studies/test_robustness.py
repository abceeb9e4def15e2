"""Tests of the robustness Monte Carlo (quick mode): distributions, outcomes, determinism."""

import json

import numpy as np
import pytest

from flexcontrol.studies.framework import run_cases, run_study
from flexcontrol.studies.builtin import robustness as rb
from flexcontrol.studies.setup import OUTCOMES, classify


@pytest.fixture(scope="module")
def study(tmp_path_factory, arm):
    out = tmp_path_factory.mktemp("results")
    res = run_study(rb.NAME, arm, out, quick=True)
    return out, res


def test_draws_stay_inside_the_stated_distributions(arm):
    nominal = arm.parameters.to_dict()
    rng = np.random.default_rng(0)
    for _ in range(200):
        p = rb.draw_plant(nominal, rng)
        assert max(0.0, nominal["payload"]["mass"] - 0.1) <= p["payload"]["mass"] <= nominal["payload"]["mass"] + 0.1
        for k in ("link1", "link2"):
            r = p[k]["flexural_rigidity"] / nominal[k]["flexural_rigidity"]
            assert 0.9 <= r <= 1.1 and p[k]["modes"] in (3, 4) and len(p[k]["damping"]) == p[k]["modes"]
            assert all(0.0 <= z <= 0.02 for z in p[k]["damping"])
        for k in ("hub1", "hub2"):
            assert 0.8 <= p[k]["inertia"] / nominal[k]["inertia"] <= 1.2


def test_cases_are_seeded_by_their_index(arm):
    a, b = rb.make_cases(arm, True), rb.make_cases(arm, True)
    assert a == b  # the same draws every time
    assert len({json.dumps(c["plant"], sort_keys=True) for c in a if c["controller"] == "lqr"}) == rb.PLANTS["linear"][0]


def test_perturbed_loop_applies_gain_and_one_sample_delay():
    calls = iter([np.array([1.0, 2.0]), np.array([3.0, 4.0])])
    loop = rb.PerturbedLoop(lambda t, y: next(calls), gain=(2.0, 0.5), delay=True)
    loop.reset()
    assert np.array_equal(loop(0.0, None), [0.0, 0.0])  # the delayed sample: nothing yet
    assert np.array_equal(loop(0.001, None), [2.0, 1.0])  # the first command, scaled


def test_model_breakdown_is_never_an_instability():
    assert classify("model-invalid", {"tip_settling_time_s": 1.0}) == "model-invalid"
    assert classify("diverged", {}) == "unstable"


def test_quick_monte_carlo(study, arm):
    out, res = study
    doc = json.loads((out / rb.NAME / "results.json").read_text())
    rows = {r[0]: r for r in doc["tables"][0]["rows"]}
    i = 0
    for name, label, family in rb.CONTROLLERS:
        assert rows[label][1] == rb.PLANTS[family][i] * rb.DRAWS[i]
        # the outcome percentages of each controller add up to 100 (printed to 3 significant figures)
        assert abs(sum(float(v) for v in rows[label][2:2 + len(OUTCOMES)]) - 100.0) < 0.5
    # physics: the default LQR, designed with margins, settles on most perturbed plants
    assert res.metrics["lqr_settled_runs"] >= 0.5 * res.metrics["lqr_runs"]
    assert doc["findings"] and doc["seeds"]["monte_carlo"] == rb.SEED


def test_results_are_bit_identical_serial_and_pool(study, arm, tmp_path):
    out, _ = study
    cases = [c for c in rb.make_cases(arm, True) if c["controller"] in ("pd", "dlqr")][:2]
    cases = [dict(c, duration=0.5, draws=1) for c in cases]
    a = run_cases(cases, rb.evaluate_case, out_dir=tmp_path / "a", executor="serial")
    b = run_cases(cases, rb.evaluate_case, out_dir=tmp_path / "b", executor="local")
    assert json.dumps(a) == json.dumps(b)
