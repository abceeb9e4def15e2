"""The generated C of the nonlinear MPC's real-time iteration (flexcontrol.mpc.codegen_rti): the
same torques as the Python controller, a closed loop that reaches the target, no allocation in the
step, and the command line's refusals."""

import dataclasses
import hashlib
import re
import shutil
import subprocess
import types
from pathlib import Path

import numpy as np
import pytest
from conftest import locked, session_folder

import flexcontrol as fc
from flexcontrol import Arm
from flexcontrol.cli.app import main
from flexcontrol.errors import InputError
from flexcontrol.mpc.codegen_rti import check_exportable, export_rti
from flexcontrol.mpc.factory import build

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="needs a C compiler and make")

# The replay bar. Both controllers make the same floating-point operations up to the order of a
# few sums (numpy's matrix products against plain loops), i.e. they differ by rounding, ~1e-16
# relative; the condensed Hessian's condition number (~1e5) lifts that to ~1e-11 relative on the
# QP solution, and the same DAQP sources and flags take the same active-set steps. 1e-8 N m (the
# requirement) leaves three orders of magnitude for that; a different active set or a different
# linearisation shows up as 1e-4 N m or more.
REPLAY_BAR = 1e-8


def _other_arm():
    """The preset with twice the payload and a 20 % softer second link."""
    p = Arm.from_preset().parameters
    l2 = dataclasses.replace(p.link2, flexural_rigidity=0.8 * p.link2.flexural_rigidity)
    return Arm(dataclasses.replace(p, link2=l2, payload=dataclasses.replace(p.payload, mass=2 * p.payload.mass)))


def _light_arm():
    """The preset with half the payload and a 50 % stiffer first link."""
    p = Arm.from_preset().parameters
    l1 = dataclasses.replace(p.link1, flexural_rigidity=1.5 * p.link1.flexural_rigidity)
    return Arm(dataclasses.replace(p, link1=l1, payload=dataclasses.replace(p.payload, mass=0.5 * p.payload.mass)))


def tree_digest(out, parts, drop=None):
    """SHA-256 of the files ``parts`` (files or folders under ``out``), without the lines matching
    the regular expression ``drop`` (a generator's date stamp)."""
    h = hashlib.sha256()
    for part in parts:
        files = [out / part] if (out / part).is_file() else sorted(f for f in (out / part).rglob("*") if f.is_file())
        for f in files:
            text = f.read_bytes()
            if drop is not None:
                text = re.sub(drop, b"", text, flags=re.M)
            h.update(f.relative_to(out).as_posix().encode() + b"\0" + hashlib.sha256(text).digest())
    return h.hexdigest()


def make_sharing(out, cmd, objects, cache, digest):
    """Run ``cmd`` (make in the exported project ``out``) with the object files ``objects`` (paths
    under ``out``) compiled once per session: the first project compiles them with its own Makefile
    rule, the later ones start from copies, made after their export and so newer than their
    sources (make keeps them). ``digest`` (:func:`tree_digest` of the objects' sources, headers and
    Makefile) keys the copies: a project whose inputs differ compiles its own."""
    cached = cache / digest
    with locked(f"{cache}.lock"):
        if not (cached / ".complete").exists():
            subprocess.run(cmd + objects, check=True, capture_output=True)
            shutil.rmtree(cached, ignore_errors=True)      # a copy that stopped part-way
            cached.mkdir(parents=True)
            for o in objects:
                shutil.copyfile(out / o, cached / Path(o).name)
            (cached / ".complete").touch()
        else:
            for o in objects:
                (out / o).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(cached / Path(o).name, out / o)
    subprocess.run(cmd, check=True, capture_output=True)


@pytest.fixture(scope="session")
def daqp_cache(tmp_path_factory):
    """Folder of DAQP's object files for :func:`make_sharing`: every exported project holds the
    same vendored DAQP sources and compiles them with the same rule and flags (DAQP is most of a
    project's build)."""
    return session_folder(tmp_path_factory, "rti-daqp-objects")


def _export_and_make(mpc, out, daqp_cache):
    export_rti(mpc, out)
    cmd = ["make", "-s", "-j2", "-C", str(out)]          # the Makefile's own flags
    objects = [f"build/daqp_{f.stem}.o" for f in sorted((out / "daqp" / "src").glob("*.c"))]
    make_sharing(out, cmd, objects, daqp_cache, tree_digest(out, ["Makefile", "daqp"]))
    return out


class _Recorder:
    """A control law that records its calls: the sample times and states it was given and the
    torques it returned."""

    def __init__(self, law):
        self.law, self.calls = law, []

    def reset(self):
        self.law.reset()
        self.calls = []

    def __call__(self, t, x):
        u = np.array(self.law(t, x), float)
        self.calls.append((float(t), np.array(x, float), u))
        return u


def _python_run(arm, ctrl, duration):
    """A Python closed loop of ``ctrl`` (a sampled controller) from rest; returns the sample times,
    the states the controller was given (and the run's last state, the sample after the run) and
    its torques for them: the rows of the replay and the torques to compare."""
    law = _Recorder(ctrl.controller)
    loop = types.SimpleNamespace(controller=law, rate=ctrl.rate, arm=ctrl.arm, torque_limit=ctrl.torque_limit)
    tr = fc.simulate(arm, np.zeros(arm.nq), duration=duration, controller=loop)
    assert len(law.calls) == round(duration * ctrl.rate)            # one call per sample
    law(float(tr.t[-1]), np.concatenate([tr.q[-1], tr.qd[-1]]))
    return tuple(np.array(v) for v in zip(*law.calls))


def _c_replay(out, ts, xs, tmp_path):
    """The generated controller's torques for the sampled states (``mpc_replay``)."""
    csv = tmp_path / "states.csv"
    np.savetxt(csv, np.column_stack([ts, xs]), delimiter=",")
    r = subprocess.run([str(out / "mpc_replay"), str(csv)], capture_output=True, text=True, timeout=60, check=True)
    return np.loadtxt(r.stdout.splitlines(), delimiter=",", ndmin=2)


def _replay_error(arm, make, out, duration, tmp_path):
    ctrl = make()
    ts, xs, upy = _python_run(arm, ctrl, duration)
    assert not np.any(ctrl.design.statistics().fallback)
    uc = _c_replay(out, ts, xs, tmp_path)
    assert uc.shape == upy.shape
    assert np.max(np.abs(upy)) > 0.1            # the manoeuvre drives the arm
    return float(np.max(np.abs(uc - upy))), upy


@pytest.fixture(scope="module")
def preset_build(tmp_path_factory, daqp_cache):
    """The default controller of the acceptance check (horizon 30, 100 Hz), exported and built."""
    arm = Arm.from_preset()
    ctrl = fc.build_controller("nmpc-rti", arm, target=(0.5, 0.5))
    return arm, _export_and_make(ctrl.design, tmp_path_factory.mktemp("rti_preset"), daqp_cache)


def test_replay_matches_python_on_the_preset(preset_build, tmp_path):
    arm, out = preset_build
    make = lambda: fc.build_controller("nmpc-rti", arm, target=(0.5, 0.5))  # noqa: E731
    assert _replay_error(arm, make, out, 1.0, tmp_path)[0] <= REPLAY_BAR


def test_replay_matches_python_on_another_arm(tmp_path, monkeypatch, daqp_cache):
    # the Python controller on CasADi's virtual machine: its shooting map and sensitivities are
    # CasADi's own evaluation, not the C that the export shares with the compiled controller (the
    # results are the same to rounding)
    monkeypatch.setenv("FLEXCONTROL_NO_COMPILE", "1")
    arm = _other_arm()
    make = lambda: fc.build_controller("nmpc-rti", arm, target=(0.4, -0.3), horizon=12,  # noqa: E731
                                       torque_limit=(0.3, 0.15))
    out = _export_and_make(make().design, tmp_path / "c", daqp_cache)
    err, u = _replay_error(arm, make, out, 0.6, tmp_path)
    assert err <= REPLAY_BAR
    assert np.max(np.abs(u[:, 0])) == pytest.approx(0.3, abs=1e-12)    # the torque limit binds
    assert _loop_error(out, 6.0) <= 0.01                                # slower with the limit


def test_replay_and_closed_loop_on_a_third_arm(tmp_path, monkeypatch, daqp_cache):
    monkeypatch.setenv("FLEXCONTROL_NO_COMPILE", "1")                  # as above
    arm = _light_arm()
    make = lambda: fc.build_controller("nmpc-rti", arm, target=(-0.3, 0.6), horizon=20)  # noqa: E731
    out = _export_and_make(make().design, tmp_path / "c", daqp_cache)
    assert _replay_error(arm, make, out, 0.5, tmp_path)[0] <= REPLAY_BAR
    assert _loop_error(out) <= 0.01


def _loop_error(out, duration=None):
    """Final joint error of the generated closed loop (its last line), rad; no fallback on the way."""
    r = subprocess.run([str(out / "mpc_loop")] + ([] if duration is None else [str(duration)]), capture_output=True,
                       text=True, timeout=120, check=True)
    assert re.search(r"^fallbacks: 0 of \d+ samples$", r.stdout, re.M)
    assert re.search(r"^tip error: final \S+ m, RMS \S+ m$", r.stdout, re.M)
    return float(re.fullmatch(r"final joint error (\S+) rad at t = \S+ s", r.stdout.strip().splitlines()[-1]).group(1))


def test_fallbacks_match_python(tmp_path, daqp_cache):
    """A QP iteration limit of 2 with binding torque limits: failed solves, the shifted previous plan,
    the saturated LQR and the cold restarts after them take the same course in C as in Python."""
    from flexcontrol.mpc.nonlinear import NonlinearMPC
    from flexcontrol.mpc.settings import OSQPSettings

    arm = Arm.from_preset()
    p = build("nmpc-rti", arm, target=(0.5, 0.5), horizon=10, torque_limit=(0.3, 0.15)).problem
    make = lambda: NonlinearMPC(p, mode="rti", settings=OSQPSettings(max_iter=2))  # noqa: E731
    out = _export_and_make(make(), tmp_path / "c", daqp_cache)
    ctrl = make()
    ts, xs, upy = _python_run(arm, ctrl, 0.6)
    kinds = set(ctrl.statistics().fallback_kind[:-1])              # the run's samples
    assert {"lqr", "shifted-plan"} <= kinds
    uc = _c_replay(out, ts, xs, tmp_path)
    assert uc.shape == upy.shape
    assert np.max(np.abs(uc - upy)) <= REPLAY_BAR


def test_closed_loop_reaches_the_target(preset_build):
    _, out = preset_build
    r = subprocess.run([str(out / "mpc_loop")], capture_output=True, text=True, timeout=120, check=True)
    lines = r.stdout.strip().splitlines()
    err = float(re.search(r"final joint error ([0-9.eE+-]+) rad", lines[-1]).group(1))
    assert err <= 0.01
    assert "fallbacks: 0 of 300" in r.stdout
    assert re.search(r"feedback: median [0-9.]+ us, p99 [0-9.]+ us, max", r.stdout)


_NOALLOC = r"""
#include <stdio.h>
#include <stddef.h>
#include "fc_rti.h"
static int counting = 0; static long calls = 0;
void *__real_malloc(size_t); void *__real_calloc(size_t, size_t); void *__real_realloc(void *, size_t);
void *__wrap_malloc(size_t n) { calls += counting; return __real_malloc(n); }
void *__wrap_calloc(size_t n, size_t m) { calls += counting; return __real_calloc(n, m); }
void *__wrap_realloc(void *p, size_t n) { calls += counting; return __real_realloc(p, n); }
int main(void) {
  double x[64] = {0}, u[2];
  if (fc_rti_init() != 0) return 1;
  counting = 1;
  for (int k = 0; k < 50; ++k) { fc_rti_step(k / fc_rti_rate(), x, u); x[0] += 0.01; x[1] += 0.01; }
  fc_rti_init();
  fc_rti_step(0.0, x, u);
  printf("%ld\n", calls);
  return 0;
}
"""


def test_the_step_does_not_allocate(preset_build, tmp_path):
    _, out = preset_build
    (tmp_path / "noalloc.c").write_text(_NOALLOC)
    objs = [str(p) for p in sorted((out / "build").glob("*.o"))]
    exe = tmp_path / "noalloc"
    subprocess.run(["cc", "-std=c99", "-I", str(out), str(tmp_path / "noalloc.c"), *objs, "-o", str(exe), "-lm",
                    "-Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc"], check=True, capture_output=True)
    r = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60, check=True)
    assert r.stdout.strip() == "0"


def test_unsupported_controllers_are_refused():
    arm = Arm.from_preset()
    with pytest.raises(InputError, match="torque_rate"):
        check_exportable(build("nmpc-rti", arm, target=(0.5, 0.5), horizon=5, torque_rate_limit=(10.0, 10.0)))
    with pytest.raises(InputError, match="mode 'rti'"):
        check_exportable(build("lmpc", arm, target=(0.5, 0.5), horizon=5))


def test_cli_refuses_bad_output_and_leaves_nothing_behind(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("x")
    assert main(["export", "mpc", "nmpc-rti", "--out", str(f)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0] and "not a directory" in err[0]
    assert main(["export", "mpc", "nmpc-rti", "--out", str(tmp_path / "c"), "--horizon", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--horizon" in err[0] and "(got 0)" in err[0]
    assert main(["export", "mpc", "nmpc-rti", "--out", str(tmp_path / "c"), "--target", "nan", "0"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]      # no project, no temporary sibling
