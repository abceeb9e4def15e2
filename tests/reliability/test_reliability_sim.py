"""Resource budgets, no silent change and kept partial results of :func:`flexcontrol.simulate`."""

import numpy as np
import pytest

from flexcontrol import LinearStateFeedback, simulate
from flexcontrol.errors import InputError
from flexcontrol.limits import DEFAULT_MAX_MEMORY, check_samples, memory_budget, simulation_bytes

ZERO = np.zeros((2, 12))


def test_memory_estimate_per_sample():
    # 8-byte floats: 3 state-sized series and 16 scalars per sample (documented in flexcontrol.limits)
    assert simulation_bytes(1, 12) == 8 * (3 * 12 + 16)
    assert simulation_bytes(10, 4) == 10 * 8 * 28


@pytest.mark.parametrize("kwargs,message", [
    (dict(duration=1e5), r"simulation needs 41.6 GB for 100000001 samples \(duration 100000 s, output step 0.001 s\) of 12 states"),
    (dict(duration=1.0, dt=1e-9), r"simulation needs 416 GB for 1000000000 samples"),
    (dict(duration=1.0, dt=1e-300), r"needs more than 2147483646 output samples"),
    (dict(duration=1.0, controller=LinearStateFeedback(ZERO), rate=1e9), r"needs 416 GB for 1000000001 samples \(duration 1 s at 1e\+09 Hz\)"),
    (dict(duration=1e10, controller=LinearStateFeedback(ZERO), rate=1e308), r"needs more than 2147483646 output samples"),
])
def test_oversized_requests_are_refused_before_allocating(arm, kwargs, message):
    with pytest.raises(InputError, match=message) as exc:
        simulate(arm, np.zeros(6), **kwargs)
    assert "\n" not in str(exc.value)


def test_budget_from_keyword_and_environment(arm, monkeypatch):
    assert memory_budget() == DEFAULT_MAX_MEMORY == 2 * 1024 ** 3
    # 1 s at 1 ms: 1001 samples x 416 B = 416 416 B
    with pytest.raises(InputError, match="above the memory limit of 400 kB"):
        simulate(arm, np.zeros(6), duration=1.0, max_memory=4e5)
    assert simulate(arm, np.zeros(6), duration=1.0, max_memory=4.2e5).success
    monkeypatch.setenv("FLEXCONTROL_MAX_MEMORY", "400K")
    assert memory_budget() == 400 * 1024
    with pytest.raises(InputError, match="above the memory limit of 409.6 kB"):
        simulate(arm, np.zeros(6), duration=1.0)
    monkeypatch.setenv("FLEXCONTROL_MAX_MEMORY", "64G")
    assert check_samples(1e8 + 1, nx=12) == 100_000_001  # 41.6 GB fits 64 GiB
    monkeypatch.setenv("FLEXCONTROL_MAX_MEMORY", "lots")
    with pytest.raises(InputError, match="FLEXCONTROL_MAX_MEMORY must be a number of bytes"):
        memory_budget()
    with pytest.raises(InputError, match="max_memory must be a finite number of bytes > 0"):
        memory_budget(float("nan"))


@pytest.mark.parametrize("rate,duration", [(1e-9, 1.0), (0.5, 1.0), (3.0, 1.2)])
def test_duration_not_fitting_the_rate_is_an_error(arm, rate, duration):
    with pytest.raises(InputError, match=r"duration must be a whole number of controller samples"):
        simulate(arm, np.zeros(6), duration=duration, controller=LinearStateFeedback(ZERO), rate=rate)


@pytest.mark.parametrize("value", [2 ** 31, 0, 10_001, 1.5, True])
def test_integer_options_range_checked_before_c(arm, value):
    with pytest.raises(InputError, match=r"substeps must be an integer between 1 and 10000"):
        simulate(arm, np.zeros(6), duration=0.01, method="rk4", substeps=value)


def test_joint_limits_are_a_status_on_request(arm):
    # 0.05 N m on the elbow for 5 s turns it to 6.5 rad, beyond the declared theta2 range [-pi, pi]
    free = simulate(arm, np.zeros(6), duration=5.0, dt=0.01, torque="const:0,0.05")
    assert free.success and free.q[-1, 1] > 2 * np.pi  # without the option: not checked (opt-in)
    tr = simulate(arm, np.zeros(6), duration=5.0, dt=0.01, torque="const:0,0.05", joint_limits=True)
    assert tr.status == "joint-limit" and not tr.success and tr.t[-1] < 5.0
    assert tr.q[-1, 1] <= np.pi and "theta2 [-3.142, 3.142] rad" in tr.message


@pytest.mark.parametrize("method", ["dop853", "bdf"])
def test_raising_controller_keeps_the_partial_trajectory(arm, method):
    def controller(t, y):
        if t >= 0.05:
            raise RuntimeError("solver\nfailed")
        return np.array([0.1, 0.0])

    tr = simulate(arm, np.zeros(6), duration=0.1, controller=controller, rate=1000, method=method)
    assert tr.status == "controller-error" and not tr.success
    assert tr.message == "the controller raised RuntimeError at t = 0.05 s: solver failed"
    # samples 0 .. 50 (t = 0 .. 0.05 s) are kept, with the torque that was applied
    assert len(tr) == 51 and tr.t[-1] == pytest.approx(0.05, abs=1e-15)  # the grid's own k / rate
    assert np.all(tr.u == [0.1, 0.0]) and tr.q[-1, 0] > 0
    assert tr.info["t_fail"] == pytest.approx(0.05, abs=1e-15)


def test_controller_returning_garbage_is_an_interface_error(arm):
    # not a failure of the run but of the controller's interface: refused, not a status
    with pytest.raises(InputError, match="controller must return two torques"):
        simulate(arm, np.zeros(6), duration=0.01, controller=lambda t, y: "no")


def test_unusable_inertia_at_rest_is_a_parameter_error():
    import dataclasses

    from flexcontrol import Arm, ParameterError

    base = Arm.from_preset().parameters
    # a 1e9 kg payload on 0.1 kg links: B(0) loses positive definiteness to round-off
    with pytest.warns(UserWarning, match="payload.mass"), pytest.raises(
            ParameterError, match=r"inertia matrix at rest that is not positive definite to working precision"):
        Arm(dataclasses.replace(base, payload=dataclasses.replace(base.payload, mass=1e9)))


def test_failed_plot_leaves_no_out_file(tmp_path, monkeypatch, capsys):
    from flexcontrol.cli.app import main
    from flexcontrol.viz import plotting

    def broken(fig, path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plotting, "save_figure", broken)
    out, plot = tmp_path / "run.npz", tmp_path / "run.png"
    rc = main(["simulate", "--duration", "0.01", "--out", str(out), "--plot", str(plot)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and err == ["error: [Errno 28] No space left on device"], err
    assert sorted(tmp_path.iterdir()) == []


@pytest.mark.parametrize("method", ["dop853", "rk4", "bdf"])
def test_overflowing_run_is_a_status_without_messages(arm, method, capfd):
    # 1e308 N m overflows at once: a status, and no solver or numpy warning on the terminal
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tr = simulate(arm, np.zeros(6), duration=0.01, torque="const:1e308,0", method=method)
    assert tr.status in ("diverged", "step-size") and len(tr) == 1
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_write_errors_name_the_requested_file(tmp_path):
    from flexcontrol.io import atomic_path

    target = tmp_path / "run.npz"
    with pytest.raises(OSError) as exc:
        with atomic_path(target) as tmp:
            raise OSError(28, "No space left on device", str(tmp))
    assert str(exc.value) == f"[Errno 28] No space left on device: {str(target)!r}"
    assert sorted(tmp_path.iterdir()) == []  # neither the staging file nor the target
