"""The study commands say what they compile and how long it took (a fresh machine's first run)."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

#: A study script of its own: one short open-loop run, which needs the simulator's driver and the
#: model's functions compiled, as every built-in study's simulations do.
SHORT_STUDY = '''"""One short open-loop run."""
import numpy as np

from flexcontrol import simulate
from flexcontrol.studies.framework import StudyResult

NAME = "short-run"
TITLE = "Short run"


def run(arm, out_dir, *, quick, progress):
    tr = simulate(arm, np.zeros(arm.nq), duration=0.01, torque="const:0.1,0")
    return StudyResult(name=NAME, title=TITLE, summary="One short run.", success=tr.success, status=tr.status,
                       message=tr.message)
'''


def _study(study, cache, out):
    env = dict(os.environ, FLEXCONTROL_CACHE=str(cache))
    return subprocess.run([sys.executable, "-m", "flexcontrol.cli.app", "study", "run", study, "--quick",
                           "--out", str(out)], capture_output=True, text=True, env=env, timeout=600)


def _prints_its_compilations_once(study, tmp_path):
    r = _study(study, tmp_path / "cache", tmp_path / "r")
    assert r.returncode == 0, r.stderr[-500:]
    started = re.findall(r"^compiling (\S+) \(\d+ kB of C, -O\d\)$", r.stderr, re.M)
    done = re.findall(r"^compiled (\S+) in [0-9.]+ s$", r.stderr, re.M)
    assert "fc_driver" in started and sorted(started) == sorted(done)
    # a second run finds everything in the cache: nothing to say
    r2 = _study(study, tmp_path / "cache", tmp_path / "r2")
    assert r2.returncode == 0 and "compiling" not in r2.stderr


def test_a_study_on_an_empty_cache_prints_its_compilations(tmp_path):
    script = tmp_path / "short_run.py"
    script.write_text(SHORT_STUDY)
    _prints_its_compilations_once(str(script), tmp_path)


@pytest.mark.slow
def test_a_built_in_study_on_an_empty_cache_prints_its_compilations(tmp_path):
    _prints_its_compilations_once("open-loop-response", tmp_path)
