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
