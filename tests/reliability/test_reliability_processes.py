"""Kill and resume: a study killed with SIGTERM or SIGKILL leaves no process behind (pool workers
and multiprocessing's helpers end with their parent), and a rerun resumes from the stored cases."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

CMD = [sys.executable, "-m", "flexcontrol.cli.app", "study", "run", "robustness", "--quick", "--out", "res"]
#: The pool's watchdog polls its parent every 0.5 s; a worker busy in a case exits at the next poll.
#: 20 s leaves room for a loaded 2-core machine.
GRACE_S = 20.0


def _start(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    # its own session: every process it starts carries its session id, even once re-parented to init
    return subprocess.Popen(CMD, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _session(sid: int) -> list[psutil.Process]:
    """Live processes of session ``sid`` (zombies excluded: they hold no resources)."""
    out = []
    for p in psutil.process_iter(["pid"]):
        try:
            if os.getsid(p.pid) == sid and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except (ProcessLookupError, PermissionError, psutil.Error):
            continue
    return out


def _wait_for_workers(proc, tmp_path, *, cases: int = 0, timeout: float = 120.0) -> list[psutil.Process]:
    """Wait until the pool's workers run (and ``cases`` case files are stored); their processes."""
    cdir = Path(tmp_path, "res", "robustness", "cases")
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        assert proc.poll() is None, proc.communicate()
        kids = psutil.Process(proc.pid).children(recursive=True)
        workers = [p for p in kids if "spawn_main" in " ".join(_cmdline(p))]
        if len(workers) >= 2 and len(list(cdir.glob("*.json"))) >= cases:
            return kids
        time.sleep(0.2)
    raise AssertionError("the study's workers did not start")


def _cmdline(p) -> list[str]:
    try:
        return p.cmdline()
    except psutil.Error:
        return []


def _gone(sid: int, kids) -> list:
    end = time.monotonic() + GRACE_S
    while time.monotonic() < end:
        alive = [p for p in kids if p.is_running() and p.status() != psutil.STATUS_ZOMBIE] + _session(sid)
        if not alive:
            return []
        time.sleep(0.2)
    return alive


def test_sigterm_ends_the_study_and_its_workers(tmp_path):
    proc = _start(tmp_path)
    kids = _wait_for_workers(proc, tmp_path)
    proc.send_signal(signal.SIGTERM)  # the parent only: it must end its workers itself
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert _gone(proc.pid, kids) == []
    # no half-written file: the results file is absent (the study did not finish), no staging files
    sdir = tmp_path / "res" / "robustness"
    assert not (sdir / "results.json").exists()
    assert not [p for p in sdir.rglob("*") if p.name.startswith(".") or p.suffix == ".tmp"]
    # nothing but one-line messages: the pool's manager thread must not print a traceback when the
    # pending futures were cancelled before the workers were killed (CPython gh-107219)
    assert "Traceback" not in err, err


def _sigkill(tmp_path, cases: int):
    proc = _start(tmp_path)
    kids = _wait_for_workers(proc, tmp_path, cases=cases)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    # the workers (and the resource tracker) were re-parented; the watchdog must end them
    assert _gone(proc.pid, kids) == []


def test_sigkill_leaves_no_process(tmp_path):
    _sigkill(tmp_path, cases=0)


@pytest.mark.slow
def test_sigkill_then_rerun_resumes(tmp_path):
    _sigkill(tmp_path, cases=2)
    cdir = tmp_path / "res" / "robustness" / "cases"
    before = {p.name: p.stat().st_mtime_ns for p in cdir.glob("*.json")}
    assert len(before) >= 2
    r = subprocess.run(CMD, cwd=tmp_path, env=dict(os.environ, MPLBACKEND="Agg"), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    after = {p.name: p.stat().st_mtime_ns for p in cdir.glob("*.json")}
    # every case stored before the kill is reused as it was (not recomputed), the rest completed
    assert {k: after[k] for k in before} == before
    assert len(after) == 12  # the quick robustness sweep: 12 cases
    assert (tmp_path / "res" / "robustness" / "results.json").exists()
