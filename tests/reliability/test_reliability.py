"""Faults injected on purpose, property-based checks and determinism of result files."""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexcontrol import Arm, FlexcontrolWarning, LinearStateFeedback, ModeSolveError, Trajectory, simulate
from flexcontrol.model import modes as modes_module

SETTINGS = settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def test_unbracketed_root_names_the_mode(monkeypatch):
    # a frequency function that never changes sign: the solver must say which mode it lost
    monkeypatch.setattr(modes_module, "_det", lambda b, mu, j: 1.0 + b)
    modes_module._roots.cache_clear()  # roots already found with the true function are remembered
    with pytest.raises(ModeSolveError, match="could not bracket mode 1"):
        modes_module.frequency_roots(0.0, 0.0, 2)


def test_diverging_sampled_loop_is_a_status(arm):
    K = np.zeros((2, 12))
    K[0, 0] = K[1, 1] = -20.0
    # positive joint feedback at 10 Hz: the loop diverges (RK4 takes the plant's step, so the
    # integrator itself stays stable); the run must end with a status and finite arrays
    with pytest.warns(FlexcontrolWarning, match=r"rate = 10 Hz cannot resolve the highest modelled mode \(29.\d+ Hz; Nyquist rate 5"):
        tr = simulate(arm, np.r_[0, 0, 0, 0, 0, 1e-3], duration=20.0, controller=LinearStateFeedback(K), rate=10.0,
                      method="rk4", substeps=1)
    assert not tr.success and tr.status in ("diverged", "model-invalid", "step-size")
    assert all(np.all(np.isfinite(a)) for a in (tr.q, tr.qd, tr.u, tr.tip, tr.energy))


def test_result_files_bit_identical_for_identical_inputs(arm, tmp_path):
    a = simulate(arm, np.zeros(6), duration=0.3, torque="pulse:0.1,0,0.1")
    b = simulate(arm, np.zeros(6), duration=0.3, torque="pulse:0.1,0,0.1")
    for suffix in (".npz", ".csv"):
        pa, pb = a.save(tmp_path / f"a{suffix}"), b.save(tmp_path / f"b{suffix}")
        assert pa.read_bytes() == pb.read_bytes()


@SETTINGS
@given(z1=st.floats(0.001, 0.3), z2=st.floats(0.001, 0.3), seed=st.integers(0, 2**31))
def test_energy_non_increasing_with_damping_and_no_input(z1, z2, seed):
    base = Arm.from_preset().parameters
    p = dataclasses.replace(base, link1=dataclasses.replace(base.link1, damping=(z1, z2)),
                            link2=dataclasses.replace(base.link2, damping=(z2, z1)))
    arm = _cached(p)
    rng = np.random.default_rng(seed)
    q0 = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-0.01, 0.01, 4)]
    qd0 = np.r_[rng.normal(size=2), rng.normal(scale=0.05, size=4)]
    tr = simulate(arm, q0, qd0, duration=0.5, dt=5e-3, rtol=1e-11, atol=1e-13)
    assert tr.success
    # dissipation only: E never rises by more than the integration tolerance
    assert np.max(np.diff(tr.energy)) <= 1e-9 * tr.energy[0]


_ARMS: dict = {}


def _cached(p):
    key = p.to_toml()
    if key not in _ARMS:
        _ARMS[key] = Arm(p)
    return _ARMS[key]


@SETTINGS
@given(n=st.integers(1, 40), seed=st.integers(0, 2**31))
def test_trajectory_file_round_trip(n, seed, tmp_path_factory):
    rng = np.random.default_rng(seed)
    tr = Trajectory(t=np.sort(rng.uniform(0, 10, n)), q=rng.normal(size=(n, 6)), qd=rng.normal(size=(n, 6)),
                    u=rng.normal(size=(n, 2)), tip=rng.normal(size=(n, 2)), energy=rng.uniform(0, 1, n),
                    success=bool(seed % 2), status="success" if seed % 2 else "diverged", message="m", info={"k": 1})
    d = tmp_path_factory.mktemp("rt")
    for suffix in (".npz", ".csv"):
        back = Trajectory.load(tr.save(d / f"t{suffix}"))
        for name in ("t", "q", "qd", "u", "tip", "energy"):
            np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))
        assert (back.success, back.status, back.info) == (tr.success, tr.status, tr.info)


@SETTINGS
@given(th1=st.floats(-3, 3), th2=st.floats(0.2, 2.9))
def test_linearisation_matches_finite_differences(arm, th1, th2):
    from flexcontrol.linear.system import linearize_matrices

    lm = linearize_matrices(arm, theta=(th1, th2), outputs=("tip",))
    x0 = lm.x
    f = lambda x, u: np.r_[x[6:], arm.forward_dynamics(x[:6], x[6:], u)]
    eps = 1e-6
    A = np.stack([(f(x0 + eps * e, np.zeros(2)) - f(x0 - eps * e, np.zeros(2))) / (2 * eps) for e in np.eye(12)], 1)
    B = np.stack([(f(x0, eps * e) - f(x0, -eps * e)) / (2 * eps) for e in np.eye(2)], 1)
    # central differences: truncation O(eps^2 f''') and round-off O(1e-16 |f| / eps)
    scale = np.max(np.abs(lm.A))
    assert np.max(np.abs(A - lm.A)) <= 1e-6 * scale
    assert np.max(np.abs(B - lm.B)) <= 1e-6 * np.max(np.abs(lm.B))
