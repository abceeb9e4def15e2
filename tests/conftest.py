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
