"""The code passes the linter: ``python -m ruff check`` with the rules of ``[tool.ruff]`` in
pyproject.toml (syntax errors, pyflakes, a few bugbear and pyupgrade checks) over the package,
the studies, the tests, the examples, the benchmarks and the docs scripts."""

import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_ruff_check_passes():
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", "."],
                         cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def test_the_rule_set_includes_pyflakes():
    import tomllib

    lint = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["ruff"]["lint"]
    assert {"E9", "F"} <= set(lint["select"])
