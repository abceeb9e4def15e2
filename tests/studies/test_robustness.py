"""Tests of the robustness Monte Carlo (quick mode): distributions, outcomes, determinism."""

import json

import numpy as np
import pytest

from flexcontrol.studies.framework import run_cases
from flexcontrol.studies.builtin import robustness as rb
from flexcontrol.studies.setup import OUTCOMES, classify


@pytest.fixture
def study(quick_study):
    return quick_study(rb.NAME)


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
    for _name, label, family in rb.CONTROLLERS:
        assert rows[label][1] == rb.PLANTS[family][i] * rb.DRAWS[i]
        # the outcome percentages of each controller add up to 100 (printed to 3 significant figures)
        assert abs(sum(float(v) for v in rows[label][2:2 + len(OUTCOMES)]) - 100.0) < 0.5
    # physics: the default LQR, designed with margins, settles on most perturbed plants
    assert res.metrics["lqr_settled_runs"] >= 0.5 * res.metrics["lqr_runs"]
    assert doc["findings"] and doc["seeds"]["monte_carlo"] == rb.SEED


def test_plan_plants_are_the_stated_corners(arm):
    plants = rb.plan_plants(arm)
    assert tuple(plants) == rb.PLAN_PLANTS
    p0 = arm.parameters
    for name, plant in plants.items():
        q = plant.parameters
        assert plant.model == "exact" and [m.n for m in plant.modes] == [3, 3]
        dm = {"payload -0.1 kg": -0.1, "payload +0.1 kg": 0.1}.get(name, 0.0)
        assert q.payload.mass == pytest.approx(max(0.0, p0.payload.mass + dm), abs=1e-15)
        f = {"EI -10 %": 0.9, "EI +10 %": 1.1}.get(name, 1.0)
        for k in ("link1", "link2"):
            assert getattr(q, k).flexural_rigidity == pytest.approx(f * getattr(p0, k).flexural_rigidity, rel=1e-15)


def test_arrival_is_the_last_entry_into_the_band():
    t = np.linspace(0.0, 3.0, 3001)
    end = np.array([0.5, 0.5])
    # distance 10 mm decaying as exp(-2 t): inside 1 mm after ln(10) / 2 = 1.1513 s
    tip = end + 1e-2 * np.exp(-2.0 * t)[:, None] * np.array([1.0, 0.0])
    r = rb.arrival(t, tip, end, 1.5)
    assert r["settling_s"] == pytest.approx(np.log(10.0) / 2.0, abs=1e-3)  # the 1 ms grid
    assert r["residual_m"] == pytest.approx(1e-2 * np.exp(-3.0), rel=1e-12)
    # a run that leaves the band again at the end never settled
    tip[-1] = end + [2e-3, 0.0]
    assert rb.arrival(t, tip, end, 1.5)["settling_s"] == np.inf


def test_plan_comparison_table(study):
    out, res = study
    table = next(t for t in res.tables if t["id"] == "plans")
    assert len(table["rows"]) == len(rb.PLAN_METHODS) * len(rb.PLAN_PLANTS)
    assert (out / rb.NAME / "plans.csv").exists()
    rows = {(r[0], r[1]): r for r in table["rows"]}
    # on the nominal plant (3 modes per link against the plan's 2) the inversion plan beats rigid
    # computed torque with the same feedback design by far: 1 mm RMS is the bar for the former
    inv, ct = rows[(rb.PLAN_METHODS[0], "nominal")], rows[(rb.PLAN_METHODS[1], "nominal")]
    assert inv[2] == "success" and float(inv[3]) < 1.0 and float(inv[3]) * 10 < float(ct[3])


def test_results_are_bit_identical_serial_and_pool_of_any_size(arm, tmp_path):
    from flexcontrol.studies.executors import WORKERS

    cases = [c for c in rb.make_cases(arm, True) if c["controller"] in ("pd", "lqr", "dlqr")][:3]
    cases = [dict(c, duration=0.5, draws=1) for c in cases]
    a = run_cases(cases, rb.evaluate_case, out_dir=tmp_path / "a", executor="serial")
    b = run_cases(cases, rb.evaluate_case, out_dir=tmp_path / "b", executor="local")  # the default pool
    token = WORKERS.set(3)  # more workers than this machine may have cores
    try:
        c = run_cases(cases, rb.evaluate_case, out_dir=tmp_path / "c", executor="local")
    finally:
        WORKERS.reset(token)
    assert json.dumps(a) == json.dumps(b) == json.dumps(c)


def test_workers_must_be_a_positive_count():
    from flexcontrol.errors import InputError
    from flexcontrol.studies.executors import check_workers, default_workers

    assert check_workers(None) is None and check_workers(4) == 4 and default_workers() >= 1
    for bad in (0, -1, 1.5, True, float("nan")):
        with pytest.raises(InputError, match="workers"):
            check_workers(bad)


def test_undelayed_perturbed_loop_is_the_scaled_affine_feedback(arm):
    """Without delay the perturbed loop of a set-point feedback is ``g (u0 - K y)`` (the compiled
    path); with delay it has no affine schedule and runs sample by sample."""
    from flexcontrol import build_controller

    c = build_controller("lqr", arm, target=rb.TARGET)
    g = np.array([1.08, 0.93])
    times = np.arange(5) * 1e-3
    y = np.linspace(-0.1, 0.1, 2 * arm.nq)
    loop = rb.PerturbedLoop(c.controller, g, delay=False)
    K, u0, d0 = loop.affine_schedule(times, y)
    assert d0 == 0
    loop.reset()
    for k, t in enumerate(times):
        assert np.allclose(u0[k] - K @ y, loop(float(t), y), rtol=0, atol=1e-13)   # round-off on O(1) N m
    K1, u1, d = rb.PerturbedLoop(c.controller, g, delay=True).affine_schedule(times, y)
    assert d == 1 and np.array_equal(K1, K) and np.array_equal(u1, u0)


@pytest.mark.parametrize("delay", [False, True])
def test_perturbed_loop_runs_compiled_as_it_runs_sample_by_sample(arm, delay):
    """The compiled path of the perturbed loop (gain errors, and the one-sample delay applied to the
    state the feedback acts on) gives the per-sample Python loop's run on a Monte Carlo plant, to
    round-off (1e-12: the two paths sum K (x - r) in another order)."""
    import dataclasses

    from flexcontrol import Arm, ArmParameters, build_controller, simulate

    c = build_controller("lqr", arm, target=rb.TARGET, torque_limit=rb.TORQUE_LIMIT)
    plant = Arm(ArmParameters.from_dict(rb.make_cases(arm, True)[0]["plant"]), model=rb.MC_MODEL)
    q0 = np.zeros(plant.nq)
    q0[:2] = rb.START
    g = np.array([1.08, 0.93])
    runs = []
    for compiled in (True, False):
        loop = rb.PerturbedLoop(c.controller, g, delay)
        if not compiled:
            del loop.affine_schedule
        loop.reset()
        runs.append(simulate(plant, q0, duration=1.0, controller=dataclasses.replace(c, controller=loop),
                             method=rb.METHOD, substeps=rb.MIN_SUBSTEPS))
    fast, slow = runs
    assert fast.status == slow.status == "success"
    assert np.max(np.abs(fast.q - slow.q)) < 1e-12 and np.max(np.abs(fast.u - slow.u)) < 1e-12
    assert np.array_equal(fast.u[0], [0.0, 0.0]) == delay          # nothing applied before the first sample's torque


def test_slow_controllers_are_held_at_the_loop_rate_and_delayed_one_loop_sample():
    """A 100 Hz controller in the 1 kHz loop: evaluated every tenth loop sample, held in between,
    and (delayed) applied one loop sample, 1 ms, late: the same delay as a 1 kHz design's."""
    calls = []

    def law(t, y):
        calls.append(t)
        return np.array([float(len(calls)), 0.0])

    loop = rb.PerturbedLoop(law, gain=(1.0, 1.0), delay=True, every=10)
    loop.reset()
    u = [loop(k * 1e-3, None)[0] for k in range(21)]
    assert calls == [0.0, 0.01, 0.02]
    assert u[0] == 0.0 and u[1:11] == [1.0] * 10 and u[11:21] == [2.0] * 10
    assert rb.DELAY_S == 1.0 / rb.LOOP_RATE
