import contextlib
import hashlib
import json
import os
import shutil
import types

import numpy as np
import pytest

from flexcontrol import Arm


@pytest.fixture(scope="session")
def arm():
    """The benchmark arm (De Luca & Siciliano 1991)."""
    return Arm.from_preset()


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


def random_states(rng, n, nq=6, deflection=0.02):
    """Random configurations over the whole joint range with deflections up to +-deflection m."""
    q = np.empty((n, nq))
    q[:, :2] = rng.uniform(-np.pi, np.pi, (n, 2))
    q[:, 2:] = rng.uniform(-deflection, deflection, (n, nq - 2))
    qd = rng.normal(scale=2.0, size=(n, nq))
    return q, qd


def one_error_line(stderr: str) -> str:
    """The single ``error: ...`` line of a refused command (no traceback, no internal error, at
    most the message limit)."""
    from flexcontrol.cli.common import MAX_MESSAGE

    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    assert lines[0].startswith("error: ") and "internal error" not in lines[0], lines[0]
    assert len(lines[0]) <= MAX_MESSAGE, len(lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    """A short converged plan (0.5 s tip move on the benchmark arm) saved as a plan file."""
    from flexcontrol.cli.app import main

    path = tmp_path_factory.mktemp("plan") / "plan.npz"
    assert main(["--quiet", "plan", "--from", "0.5", "0.5", "--to", "0.45", "0.55", "--duration", "0.5",
                 "--out", str(path)]) == 0
    return path


@contextlib.contextmanager
def locked(path):
    """An exclusive lock on ``path`` between the processes of one test session (POSIX ``flock``;
    without it, each process computes for itself)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def session_folder(tmp_path_factory, name):
    """``name`` in the test session's temporary folder, shared by its pytest-xdist workers."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the session's folder, shared by its workers
    return root / name


@pytest.fixture(scope="session")
def quick_study(tmp_path_factory):
    """``quick_study(name, arm=None) -> (out_dir, result)``: study ``name``'s quick run on ``arm``
    (default: the benchmark arm), computed once per test session; ``name`` a tuple of names: their
    runs in one folder, ``(out_dir, {name: result})``. Under pytest-xdist the first
    worker to ask runs it under a file lock and the others read its files: a study's files do not
    depend on the process that writes them (tests/studies/test_batch.py and
    test_results_are_deterministic check that). ``result`` holds the stored ``results.json``
    (``success``, ``message``, ``metrics``, ``figures``, ``data``, ...). Read only: a test that
    changes the files works on a copy."""
    root = session_folder(tmp_path_factory, "quick-studies")
    root.mkdir(exist_ok=True)

    def get(name, arm=None):
        from flexcontrol import Arm
        from flexcontrol.studies.framework import RESULTS_FILE, run_study

        arm = Arm.from_preset() if arm is None else arm
        p = arm.parameters
        names = (name,) if isinstance(name, str) else tuple(name)
        ident = json.dumps([names, arm.model, p.name, p.description, p.digest()])
        out = root / hashlib.sha256(ident.encode()).hexdigest()[:16]
        with locked(f"{out}.lock"):
            if not (out / ".complete").exists():
                shutil.rmtree(out, ignore_errors=True)  # a run that raised part-way
                for n in names:
                    run_study(n, arm, out, quick=True)
                (out / ".complete").touch()
        res = {n: types.SimpleNamespace(**json.loads((out / n / RESULTS_FILE).read_text())) for n in names}
        return out, (res[name] if isinstance(name, str) else res)

    return get
