"""Generated C code of the linear MPC: compiled with cc, run in closed loop against the Python controller."""

import ctypes
import shutil
import subprocess

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.mpc.codegen import export_lmpc, exportable_lmpc
from flexcontrol.mpc.problem import MPCConstraints, MPCProblem

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc)")
RATE = 100.0
LIMIT = (1.0, 0.5)


def _compile(d):
    srcs = sorted(str(p) for p in (d / "src").glob("*.c")) + [str(d / "fc_workspace.c"), str(d / "fc_mpc.c")]
    lib = d / "libfcmpc.so"
    subprocess.run(["cc", "-O2", "-std=c99", "-fPIC", "-shared", f"-I{d}", f"-I{d / 'inc' / 'public'}",
                    f"-I{d / 'inc' / 'private'}", *srcs, "-o", str(lib), "-lm"], check=True, capture_output=True)
    c = ctypes.CDLL(str(lib))
    P = ctypes.POINTER(ctypes.c_double)
    c.fc_mpc_step.argtypes = [P, P, P]
    return c, P


class _CController:
    def __init__(self, lib, P, x_ref):
        self.lib, self.P, self.x_ref = lib, P, np.ascontiguousarray(x_ref, dtype=float)
        self.status = []

    def reset(self):
        self.lib.fc_mpc_reset()
        self.status = []

    def __call__(self, t, x):
        x = np.ascontiguousarray(x, dtype=float)
        u = np.zeros(2)
        self.status.append(self.lib.fc_mpc_step(x.ctypes.data_as(self.P), self.x_ref.ctypes.data_as(self.P),
                                                u.ctypes.data_as(self.P)))
        return u


def _compare(tmp_path, horizon, duration):
    arm = Arm.from_preset()
    ocp = MPCProblem.create(arm, target=(0.5, 0.5), horizon=horizon, rate=RATE,
                            constraints=MPCConstraints(torque=LIMIT))
    mpc = exportable_lmpc(ocp)
    files = export_lmpc(mpc, tmp_path)
    assert {p.name for p in files} >= {"fc_mpc.c", "fc_mpc.h", "README.md"}
    lib, P = _compile(tmp_path)
    c = _CController(lib, P, ocp.x_ref[-1])
    tr_c = simulate(arm, np.zeros(6), duration=duration, controller=c, rate=RATE, torque_limit=False)
    tr_py = simulate(arm, np.zeros(6), duration=duration, controller=mpc, rate=RATE, torque_limit=False)
    assert not any(c.status) and not np.any(mpc.statistics().fallback)
    # the same OSQP iterations from the same data in the same order: equal to round-off (the
    # closed loop feeds differences back, so allow 1e-6 N m as the requirement states)
    np.testing.assert_allclose(tr_c.u, tr_py.u, rtol=0, atol=1e-6)
    assert np.max(np.abs(tr_c.u)) > 0.4  # the manoeuvre drives the arm (the limit is 1 N m)


def test_generated_lmpc_matches_python_quick(tmp_path):
    _compare(tmp_path, horizon=8, duration=0.3)


@pytest.mark.slow
def test_generated_lmpc_matches_python_over_the_manoeuvre(tmp_path):
    _compare(tmp_path, horizon=20, duration=3.0)
