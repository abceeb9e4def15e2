"""The package type-checks: mypy on the targets of ``[tool.mypy]`` in pyproject.toml (the declared
interfaces of flexcontrol.sim.protocols, the simulator, the linear designs, the MPC base and
linear MPC, the controller registry, and tests/typing_protocols.py, the static conformance of the
shipped controllers and plants) reports no error. The same check by hand: ``python -m mypy``."""

import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_mypy_reports_no_error(monkeypatch):
    from mypy import api

    monkeypatch.chdir(ROOT)          # the configured files are relative to the project root
    stdout, stderr, status = api.run(["--config-file", str(ROOT / "pyproject.toml")])
    assert status == 0 and "Success: no issues found" in stdout, stdout + stderr


def test_the_typed_marker_ships():
    """``py.typed`` tells type checkers of the package's users that its annotations are meant."""
    import tomllib

    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert "py.typed" in data["flexcontrol"] and (ROOT / "flexcontrol" / "py.typed").is_file()


@pytest.mark.parametrize("target", ["flexcontrol/sim/protocols.py", "tests/typing_protocols.py"])
def test_the_protocols_are_among_the_targets(target):
    import tomllib

    files = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]["files"]
    assert any(target == f or target.startswith(f.rstrip("/") + "/") for f in files)


def test_mypy_rejects_a_controller_that_breaks_the_protocol(tmp_path, monkeypatch):
    """The static check has teeth: a law without the time argument, a sampled controller without
    a rate and a plant without coordinates are type errors."""
    from mypy import api

    bad = tmp_path / "bad_controllers.py"
    bad.write_text(
        "import numpy as np\n"
        "from flexcontrol.sim.protocols import ControlLaw, Plant, SampledController\n\n\n"
        "class OneArgument:\n"
        "    def __call__(self, y: np.ndarray) -> np.ndarray:\n"
        "        return -y[:2]\n\n\n"
        "class NoRate:\n"
        "    controller = OneArgument()\n"
        "    sensor = None\n"
        "    arm = None\n"
        "    torque_limit = None\n\n\n"
        "law: ControlLaw = OneArgument()\n"
        "obj: SampledController = NoRate()\n"
        "plant: Plant = OneArgument()\n")
    monkeypatch.chdir(ROOT)
    stdout, stderr, status = api.run(["--config-file", str(ROOT / "pyproject.toml"), str(bad)])
    assert status == 1, stdout + stderr
    assert stdout.count(f"{bad.name}:") >= 3 and "Found 3 errors" in stdout, stdout
