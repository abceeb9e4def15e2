"""The FMI 2.0 FMU of the arm (flexcontrol.export.fmu), checked with a real FMI host (fmpy)."""

import ctypes
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy.fmi2 import FMU2Model  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from flexcontrol import Arm, simulate  # noqa: E402
from flexcontrol.cli.app import main  # noqa: E402
from flexcontrol.export.fmu import build_fmu  # noqa: E402
from flexcontrol.model import arm as arm_module  # noqa: E402
from flexcontrol.sim.native import compiler_available  # noqa: E402

pytestmark = pytest.mark.skipif(compiler_available() is None, reason="building an FMU needs a C compiler")

ROOT = Path(__file__).resolve().parents[2]
PULSE = "pulse:0.2,0,0.5"  # +0.2 N m on joint 1 for 0.5 s, then -0.2 N m for 0.5 s, then zero
# The same pulse as an fmpy input table (repeated times mark the jumps).
PULSE_ROWS = [(0.0, 0.2, 0.0), (0.5, 0.2, 0.0), (0.5, -0.2, 0.0), (1.0, -0.2, 0.0), (1.0, 0.0, 0.0), (2.0, 0.0, 0.0)]
# The co-simulation interface runs the simulator's own integrator (same C driver, same DOP853
# tableau and step-size control, step size carried across communication points like output
# intervals), so the two trajectories differ by floating-point round-off only (~1e-14 rad); 1e-8
# rad is the required agreement and is met with seven orders to spare.
SAME_SCHEME = 1e-8


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return build_fmu(Arm.from_preset(), tmp_path_factory.mktemp("fmu") / "arm.fmu")


def arm_nq(md):
    return len(md.derivatives) // 2


def _signal(rows):
    return np.array(rows, dtype=[("time", float), ("tau1", float), ("tau2", float)])


def _reference(arm, duration, torque, **kw):
    tr = simulate(arm, np.zeros(arm.nq), duration=duration, torque=torque, **kw)
    assert tr.success, tr.message
    return tr


def test_validates_and_describes_the_arm(fmu):
    assert validate_fmu(str(fmu.path)) == []
    md = fmpy.read_model_description(str(fmu.path))
    assert md.fmiVersion == "2.0" and md.modelExchange is not None and md.coSimulation is not None
    byname = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["tau1", "tau2"]
    assert all(byname[n].unit == "N.m" and float(byname[n].start) == 0.0 for n in ("tau1", "tau2"))
    outs = {v.name: v.unit for v in md.modelVariables if v.causality == "output"}
    assert outs == {"theta1": "rad", "theta2": "rad", "tip_x": "m", "tip_y": "m", "kappa1": "1/m", "kappa2": "1/m",
                    "w1": "m", "w2": "m"}
    states = [d.variable.derivative.name for d in md.derivatives]
    names = Arm.from_preset().state_names
    assert states == [f"q.{n}" for n in names] + [f"qd.{n}" for n in names]
    assert byname["q.delta11"].unit == "m" and byname["qd.theta1"].unit == "rad/s"
    assert byname["der(qd.theta1)"].unit == "rad/s2"
    assert {u.name for u in md.unitDefinitions} >= {"rad", "m", "N.m", "rad/s", "m/s", "1/m"}
    # no direct feedthrough (a loop closed around the FMU is no algebraic loop); der(q) = qd
    for o in md.outputs:
        assert all(d.causality != "input" for d in o.dependencies), o.variable.name
    assert {d.name for d in md.outputs[0].dependencies} == {"q.theta1"}
    assert [[d.name for d in u.dependencies] for u in md.derivatives[:arm_nq(md)]] == \
        [[f"qd.{n}"] for n in names]
    # the accelerations do not depend on theta1 (rotating the whole arm changes nothing)
    assert all("q.theta1" not in {d.name for d in u.dependencies} for u in md.derivatives)
    with zipfile.ZipFile(fmu.path) as z:
        assert f"binaries/linux64/{fmu.model_identifier}.so" in z.namelist()


def test_cosimulation_pulse_matches_simulate(fmu):
    arm = Arm.from_preset()
    tr = _reference(arm, 2.0, PULSE)
    res = fmpy.simulate_fmu(str(fmu.path), stop_time=2.0, input=_signal(PULSE_ROWS), output_interval=1e-3,
                            output=["theta1", "theta2", "tip_x", "tip_y", "w1", "w2"])
    assert np.allclose(res["time"], tr.t, rtol=0, atol=1e-12)  # same output grid (ulps of the time sums)
    err = max(np.max(np.abs(res["theta1"] - tr.q[:, 0])), np.max(np.abs(res["theta2"] - tr.q[:, 1])))
    assert err < SAME_SCHEME
    tip = np.column_stack([res["tip_x"], res["tip_y"]])
    assert np.max(np.abs(tip - tr.tip)) < SAME_SCHEME  # m; the link length 0.5 m scales rad to m
    assert np.max(np.abs(res["w1"] - arm.tip_deflections(tr.q)[:, 0])) < SAME_SCHEME


def test_cosimulation_rk4_matches_simulate_rk4(fmu):
    arm = Arm.from_preset()
    tr = _reference(arm, 1.0, "const:0.05,-0.02", method="rk4", substeps=4)
    res = fmpy.simulate_fmu(str(fmu.path), stop_time=1.0, input=_signal([(0.0, 0.05, -0.02), (1.0, 0.05, -0.02)]),
                            output_interval=1e-3, output=["theta1", "theta2"],
                            start_values={"integrator": 2, "rk4_substeps": 4})
    # same fixed-step RK4 in the same C code: round-off only
    assert np.max(np.abs(res["theta1"] - tr.q[:, 0])) < SAME_SCHEME
    assert np.max(np.abs(res["theta2"] - tr.q[:, 1])) < SAME_SCHEME


def _model_exchange(fmu):
    md = fmpy.read_model_description(str(fmu.path))
    unzip = fmpy.extract(str(fmu.path))
    m = FMU2Model(guid=md.guid, unzipDirectory=unzip, modelIdentifier=fmu.model_identifier, instanceName="arm")
    m.instantiate()
    m.setupExperiment(startTime=0.0)
    m.enterInitializationMode()
    m.exitInitializationMode()
    m.newDiscreteStates()
    m.enterContinuousTimeMode()
    return md, unzip, m


def test_model_exchange_fixed_step_rk4_matches_simulate(fmu):
    """fmpy's FMU2Model driven by the simulator's scheme: RK4, 4 steps per 1 ms sample, torque held."""
    arm = Arm.from_preset()
    tr = _reference(arm, 1.0, PULSE, method="rk4", substeps=4)
    md, unzip, m = _model_exchange(fmu)
    vr_u = [v.valueReference for v in md.modelVariables if v.causality == "input"]
    nx = 2 * arm.nq
    x = np.zeros(nx)
    xb = (ctypes.c_double * nx)()
    dxb = (ctypes.c_double * nx)()

    def f(xv, t):
        xb[:] = xv
        m.setTime(t)
        m.setContinuousStates(xb, nx)
        m.getDerivatives(dxb, nx)
        return np.array(dxb[:])

    uff = np.asarray(tr.u)
    X = [x.copy()]
    for k in range(len(tr.t) - 1):
        m.setReal(vr_u, list(uff[k]))
        h = (tr.t[k + 1] - tr.t[k]) / 4
        for i in range(4):
            t = tr.t[k] + i * h
            k1 = f(x, t)
            k2 = f(x + 0.5 * h * k1, t + 0.5 * h)
            k3 = f(x + 0.5 * h * k2, t + 0.5 * h)
            k4 = f(x + h * k3, t + h)
            x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        X.append(x.copy())
    m.terminate()
    m.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    # same scheme and step on the same compiled model: round-off only
    assert np.max(np.abs(np.array(X)[:, :arm.nq] - tr.q)) < SAME_SCHEME


def test_model_exchange_cvode_matches_simulate(fmu):
    arm = Arm.from_preset()
    tr = _reference(arm, 2.0, PULSE)
    res = fmpy.simulate_fmu(str(fmu.path), stop_time=2.0, input=_signal(PULSE_ROWS), output_interval=1e-3,
                            output=["theta1", "theta2"], fmi_type="ModelExchange", relative_tolerance=1e-11)
    t, first = np.unique(res["time"], return_index=True)  # events at the torque jumps are recorded twice
    assert np.allclose(t, tr.t, rtol=0, atol=1e-12)
    # two different adaptive integrators (CVODE at rtol 1e-11, DOP853 at rtol 1e-8, atol 1e-10):
    # each is accurate to a few 1e-9 rad over 2 s on this undamped arm (measured 2.3e-9 rad)
    err = max(np.max(np.abs(res["theta1"][first] - tr.q[:, 0])), np.max(np.abs(res["theta2"][first] - tr.q[:, 1])))
    assert err < SAME_SCHEME


def test_derivatives_and_outputs_equal_the_numpy_model(fmu, rng):
    """At random states the FMU's derivatives and outputs equal the arm's numpy evaluation."""
    arm = Arm.from_preset()
    md, unzip, m = _model_exchange(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    nx = 2 * arm.nq
    xb, dxb = (ctypes.c_double * nx)(), (ctypes.c_double * nx)()
    for _ in range(5):
        q = np.concatenate([rng.uniform(-np.pi, np.pi, 2), rng.uniform(-0.02, 0.02, arm.nq - 2)])
        qd = rng.normal(scale=2.0, size=arm.nq)
        u = rng.normal(scale=0.2, size=2)
        xb[:] = np.concatenate([q, qd])
        m.setContinuousStates(xb, nx)
        m.setReal([vr["tau1"], vr["tau2"]], list(u))
        m.getDerivatives(dxb, nx)
        qdd = arm.forward_dynamics(q, qd, u)
        # generated-C Cholesky vs LAPACK on the same B: agreement to ~1e-13 relative; 1e-9 leaves room
        # for the condition number of B (~1e3 here)
        assert np.allclose(dxb[:arm.nq], qd, rtol=0, atol=0)
        assert np.allclose(dxb[arm.nq:], qdd, rtol=1e-9, atol=1e-9)
        y = m.getReal([vr[n] for n in ("theta1", "theta2", "tip_x", "tip_y", "w1", "w2")])
        assert np.allclose(y[:2], q[:2], rtol=0, atol=0)
        assert np.allclose(y[2:4], arm.tip_position(q), rtol=0, atol=1e-14)  # m: round-off of one sum
        assert np.allclose(y[4:], arm.tip_deflections(q), rtol=0, atol=1e-15)
    m.terminate()
    m.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_breakdown_is_an_fmi_error_with_model_invalid(fmu, fmi_type):
    arm = Arm.from_preset()
    tr = simulate(arm, np.zeros(6), duration=1.0, torque="const:2,0")
    assert not tr.success  # the simulator stops where the tip deflection leaves the validity region
    log = []
    with pytest.raises(Exception, match="failed with status 3"):
        fmpy.simulate_fmu(str(fmu.path), stop_time=1.0, input=_signal([(0.0, 2.0, 0.0), (1.0, 2.0, 0.0)]),
                          output_interval=1e-3, output=["theta1"], fmi_type=fmi_type,
                          logger=lambda env, name, status, cat, msg: log.append(msg.decode()))
    hit = [m for m in log if m.startswith("model-invalid:")]
    assert hit, log
    t_fail = float(re.search(r"at t = ([0-9.e+-]+) s", hit[0]).group(1))
    # the FMU breaks down in the same 1 ms sample as the simulator (CVODE's steps differ in ME)
    assert abs(t_fail - tr.t[-1]) <= 1.5e-3


def test_docs_example_runs_and_matches_simulate(fmu, tmp_path, monkeypatch):
    """The fmpy example of docs/fmu.md, run on the built FMU."""
    text = (ROOT / "docs" / "fmu.md").read_text()
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    shutil.copy(fmu.path, tmp_path / "arm.fmu")
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(code, "docs/fmu.md", "exec"), ns)
    res = ns["res"]
    tr = _reference(Arm.from_preset(), float(res["time"][-1]), PULSE)
    assert np.max(np.abs(res["theta1"] - tr.q[:, 0])) < SAME_SCHEME
    assert np.max(np.abs(np.column_stack([res["tip_x"], res["tip_y"]]) - tr.tip)) < SAME_SCHEME


def test_cli_without_a_compiler_fails_in_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FLEXCONTROL_NO_COMPILE", "1")
    assert main(["export", "fmu", "--out", str(tmp_path / "a.fmu")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: no C compiler")
    assert list(tmp_path.iterdir()) == []


def test_cli_builds_other_mode_counts_and_rejects_bad_options(tmp_path, capsys):
    out = tmp_path / "one.fmu"
    assert main(["export", "fmu", "--modes", "1", "--out", str(out)]) == 0
    assert validate_fmu(str(out)) == []
    md = fmpy.read_model_description(str(out))
    assert len(md.derivatives) == 2 * 4  # theta1, theta2, delta11, delta21 and their rates
    assert "wrote" in capsys.readouterr().err
    assert main(["export", "fmu", "--model", "nonsense", "--out", str(tmp_path / "x.fmu")]) == 2
    assert "--model" in capsys.readouterr().err
    assert main(["export", "fmu", "--out", str(tmp_path / "x.zip")]) == 2
    assert not (tmp_path / "x.fmu").exists() and not (tmp_path / "x.zip").exists()


@pytest.mark.skipif("exact" not in getattr(arm_module, "MODELS", ()), reason="no exact model in this version")
def test_exact_model_fmu_matches_simulate(tmp_path):
    arm = Arm.from_preset(model="exact")
    res_b = build_fmu(arm, tmp_path / "exact.fmu")
    tr = _reference(arm, 1.0, "const:0.05,0")
    res = fmpy.simulate_fmu(str(res_b.path), stop_time=1.0, input=_signal([(0.0, 0.05, 0.0), (1.0, 0.05, 0.0)]),
                            output_interval=1e-3, output=["theta1", "theta2"])
    assert np.max(np.abs(res["theta1"] - tr.q[:, 0])) < SAME_SCHEME  # same scheme: round-off only


def test_lost_positive_definiteness_is_model_invalid(fmu):
    """With the deflection limit lifted, a hard push drives B(q) to singular: an FMI error, not NaNs."""
    log = []
    with pytest.raises(Exception, match="failed with status 3"):
        fmpy.simulate_fmu(str(fmu.path), stop_time=1.0, input=_signal([(0.0, 2.0, 0.0), (1.0, 2.0, 0.0)]),
                          output_interval=1e-3, output=["theta1"], start_values={"max_deflection": 100.0},
                          logger=lambda env, name, status, cat, msg: log.append(msg.decode()))
    assert any(m.startswith("model-invalid:") and "not positive definite" in m for m in log), log


def test_fmu_state_restores_the_trajectory(fmu):
    """fmi2GetFMUstate / fmi2SetFMUstate: rerunning from a saved state repeats the steps exactly."""
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(fmu.path))
    unzip = fmpy.extract(str(fmu.path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=fmu.model_identifier, instanceName="arm")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s.instantiate()
    s.setupExperiment(tolerance=1e-8, startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.setReal([vr["tau1"], vr["tau2"]], [0.1, -0.05])
    for k in range(100):
        s.doStep(k * 1e-3, 1e-3)
    saved = s.getFMUstate()

    def run_on():
        for k in range(100, 200):
            s.doStep(k * 1e-3, 1e-3)
        return s.getReal([vr["theta1"], vr["tip_x"], vr["w2"]])

    first = run_on()
    s.setFMUstate(saved)
    assert run_on() == first  # bit for bit: the state holds the step size too
    s.freeFMUstate(saved)
    s.terminate()
    s.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
