"""The bad-input corpus: every parameter file in tests/corpus and every CLI invocation below
must fail with one line naming field, value and reason, exit status 2, no traceback, and no
output file created or overwritten."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from flexcontrol import ParameterError
from flexcontrol.model.parameters import ArmParameters

CORPUS = Path(__file__).parent / "corpus"
EXPECTED = json.loads((CORPUS / "expected.json").read_text())


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_parameter_file_corpus(name):
    with pytest.raises(ParameterError) as exc:
        ArmParameters.from_file(CORPUS / name)
    text = str(exc.value)
    assert EXPECTED[name] in text and "\n" not in text and "(got " in text


CLI = [
    (["modes", "--params", "CORPUS/length_nan.toml"], "link1.length must be finite"),
    (["modes", "--params", "CORPUS/malformed.toml"], "is not valid TOML"),
    (["simulate", "--params", "CORPUS/EI_zero.toml", "--duration", "1", "--out", "OUT.npz"], "link1.flexural_rigidity must be > 0"),
    (["simulate", "--duration", "0", "--out", "OUT.npz"], "duration must be a finite number > 0"),
    (["simulate", "--duration", "nan", "--out", "OUT.npz"], "duration must be a finite number > 0"),
    (["simulate", "--duration", "1", "--rtol", "-1", "--out", "OUT.npz"], "rtol must be a finite number > 0"),
    (["simulate", "--duration", "1", "--dt", "0", "--out", "OUT.npz"], "dt must be a finite number > 0"),
    (["simulate", "--duration", "1", "--torque", "pulse:1,1,-1", "--out", "OUT.npz"], "pulse duration T must be > 0"),
    (["simulate", "--duration", "1", "--torque", "csv:missing.csv", "--out", "OUT.npz"], "cannot be read"),
    (["simulate", "--duration", "1", "--qd0", "1 2 3", "--out", "OUT.npz"], "--qd0 must be 6 finite numbers"),
    (["simulate", "--duration", "1", "--q0", "0 0 0 0 0 inf", "--out", "OUT.npz"], "--q0 must be 2 or 6 finite numbers"),
    (["simulate", "--duration", "1", "--out", "OUT.npz", "--plot", "OUT.gif"], "--plot must end in .png, .pdf or .svg"),
    (["simulate", "--preset", "x", "--params", "CORPUS/malformed.toml", "--duration", "1", "--out", "OUT.npz"], "exclusive"),
    (["linearize", "--theta", "0", "9"], "theta"),
    (["params", "--preset", "unknown"], "preset is not a known preset"),
]


@pytest.mark.parametrize("args,message", CLI)
def test_cli_corpus(tmp_path, args, message):
    out = tmp_path / "OUT.npz"
    out.write_bytes(b"keep")  # an existing file must not be overwritten by a failing run
    argv = [a.replace("CORPUS", str(CORPUS)).replace("OUT", str(tmp_path / "OUT")) for a in args]
    r = subprocess.run([sys.executable, "-m", "flexcontrol.cli.app"] + argv, capture_output=True, text=True,
                       cwd=tmp_path, timeout=300)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert out.read_bytes() == b"keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["OUT.npz"]


def test_corpus_size():
    assert len(EXPECTED) + len(CLI) >= 40
