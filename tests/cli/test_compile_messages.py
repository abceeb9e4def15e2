"""The study commands say what they compile and how long it took (a fresh machine's first run)."""

from __future__ import annotations

import os
import re
import subprocess
import sys


def test_a_study_on_an_empty_cache_prints_its_compilations(tmp_path):
    env = dict(os.environ, FLEXCONTROL_CACHE=str(tmp_path / "cache"))
    r = subprocess.run([sys.executable, "-m", "flexcontrol.cli.app", "study", "run", "open-loop-response", "--quick",
                        "--out", str(tmp_path / "r")], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr[-500:]
    started = re.findall(r"^compiling (\S+) \(\d+ kB of C, -O\d\)$", r.stderr, re.M)
    done = re.findall(r"^compiled (\S+) in [0-9.]+ s$", r.stderr, re.M)
    assert "fc_driver" in started and sorted(started) == sorted(done)
    # a second run finds everything in the cache: nothing to say
    r2 = subprocess.run([sys.executable, "-m", "flexcontrol.cli.app", "study", "run", "open-loop-response", "--quick",
                         "--out", str(tmp_path / "r2")], capture_output=True, text=True, env=env, timeout=600)
    assert r2.returncode == 0 and "compiling" not in r2.stderr
