"""The generated linear MPC's closed loop (flexcontrol.mpc.codegen: ``mpc_loop`` built with the
project's Makefile): it reaches the target on the preset and on two other arms, and its torques and
trajectory are those of the Python LinearMPC stepping the same plant."""

import re
import shutil
import subprocess

import numpy as np
import pytest
from test_codegen_rti import _light_arm, _other_arm

from flexcontrol import Arm
from flexcontrol.cli.app import main
from flexcontrol.mpc.codegen import export_lmpc, exportable_lmpc
from flexcontrol.mpc.codegen_common import plant_substeps
from flexcontrol.mpc.factory import build

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="needs a C compiler and make")

# The agreement bar between the C loop and the Python loop. The controllers run the same OSQP
# iterations on the same data (test_mpc_codegen: equal to round-off), and the plants are the same
# CasADi expression graph, generated C against CasADi's virtual machine: equal up to the order of
# operations, ~1e-16 relative per step. The closed loop feeds these differences back through 1000
# samples and OSQP's termination test (a residual close to eps decides between two iteration
# counts: a plan change of order eps_abs = 1e-4 times the Hessian's inverse). Measured: at most
# 3.4e-11 N m and 2e-10 in the states (a rate, rad/s; the preset, 10 s). 1e-6 N m and 1e-7 (rad, m,
# and per s) leave four orders of magnitude for that and are far below a real difference (another
# plant substep count or a missing clip moves the torques by 1e-3 N m or more).
TORQUE_BAR = 1e-6
STATE_BAR = 1e-7

CASES = {
    "preset": (Arm.from_preset, (0.5, 0.5), (1.0, 0.5)),
    "heavier-softer": (_other_arm, (0.4, -0.3), (0.3, 0.15)),
    "lighter-stiffer": (_light_arm, (-0.3, 0.6), None),
}


def _export_and_make(case, out):
    make_arm, target, limit = CASES[case]
    arm = make_arm()
    mpc = exportable_lmpc(build("lmpc", arm, target=target, horizon=20, torque_limit=limit, transition=None).problem)
    export_lmpc(mpc, out)
    subprocess.run(["make", "-s", "-j2", "-C", str(out)], check=True, capture_output=True)
    return arm, mpc


def _python_loop(arm, mpc, n):
    """The Python controller stepping the plant of mpc_loop (the same RK4 of the same ode)."""
    ode = arm.casadi_function("ode")
    p = mpc.problem
    m = plant_substeps(p.arm, p.dt)
    h = p.dt / m
    f = lambda x, u: np.asarray(ode(x, u)).ravel()  # noqa: E731
    x, rows = np.zeros(p.nx), []
    mpc.reset()
    for k in range(n):
        u = np.asarray(mpc(k * p.dt, x), float)
        rows.append(np.concatenate([[k * p.dt], x, u]))
        for _ in range(m):
            k1 = f(x, u)
            k2 = f(x + 0.5 * h * k1, u)
            k3 = f(x + 0.5 * h * k2, u)
            k4 = f(x + h * k3, u)
            x = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return np.array(rows)


def _run_loop(out, tmp_path, duration=None):
    args = [str(out / "mpc_loop")] + ([] if duration is None else [str(duration), str(tmp_path / "trace.csv")])
    r = subprocess.run(args, capture_output=True, text=True, timeout=120, check=True)
    last = r.stdout.strip().splitlines()[-1]
    err = float(re.fullmatch(r"final joint error ([0-9.eE+-]+) rad at t = [0-9.]+ s", last).group(1))
    return r.stdout, err


@pytest.mark.parametrize("case", list(CASES))
def test_closed_loop_matches_python_and_reaches_the_target(case, tmp_path):
    out = tmp_path / "c"
    arm, mpc = _export_and_make(case, out)
    stdout, err = _run_loop(out, tmp_path, duration=10)
    assert err <= 1e-3
    assert "fallbacks: 0 of 1000 samples" in stdout
    tip_final, tip_rms = map(float, re.search(r"tip error: final (\S+) m, RMS (\S+) m", stdout).groups())
    assert tip_final <= 2e-3 < tip_rms                     # it moved, and the tip settled at the target's
    assert re.search(r"^step: median [0-9.]+ us, p99 [0-9.]+ us, max [0-9.]+ us \(1000 samples\)$", stdout, re.M)
    c = np.loadtxt(tmp_path / "trace.csv", delimiter=",")
    py = _python_loop(arm, mpc, c.shape[0])
    assert c.shape == py.shape == (1000, 1 + mpc.problem.nx + 2)
    np.testing.assert_allclose(c[:, -2:], py[:, -2:], rtol=0, atol=TORQUE_BAR)
    np.testing.assert_allclose(c[:, 1:-2], py[:, 1:-2], rtol=0, atol=STATE_BAR)
    limit = CASES[case][2]
    if limit is not None:
        assert np.max(np.abs(c[:, -2])) == pytest.approx(limit[0], abs=1e-12)   # the limit binds


def test_default_run_is_ten_seconds_and_bad_durations_are_refused(tmp_path):
    out = tmp_path / "c"
    _export_and_make("preset", out)
    stdout, err = _run_loop(out, tmp_path)
    assert "(1000 samples)" in stdout and stdout.strip().endswith("at t = 10 s") and err <= 1e-3
    for bad in ("0", "-1", "abc", "nan"):
        r = subprocess.run([str(out / "mpc_loop"), bad], capture_output=True, text=True, timeout=10)
        assert r.returncode == 2 and "DURATION_S" in r.stderr and bad in r.stderr


def test_cli_writes_the_loop_and_refuses_bad_input_without_leftovers(tmp_path, capsys):
    assert main(["export", "mpc", "lmpc", "--out", str(tmp_path / "c"), "--horizon", "5"]) == 0
    assert {"Makefile", "mpc_loop.c", "fc_loop.h", "fc_plant_data.h", "fc_model.c"} <= {p.name for p in
                                                                                          (tmp_path / "c").iterdir()}
    capsys.readouterr()
    for args, field in ((["--target", "nan", "0"], "--target"), (["--rate", "-1"], "rate"),
                        (["--torque-limit", "0", "1"], "--torque-limit"), (["--horizon", "0"], "--horizon")):
        assert main(["export", "mpc", "lmpc", "--out", str(tmp_path / "d"), *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and field in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c"]          # no project, no temporary sibling
