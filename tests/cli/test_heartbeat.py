"""The heartbeat of long commands: a ``still working`` line on stderr every FLEXCONTROL_HEARTBEAT
seconds when stderr is not a terminal, none after the result, Ctrl-C and SIGTERM unchanged."""

import io
import os
import re
import signal
import subprocess
import sys
import time

import pytest
import typer

from flexcontrol.cli import common
from flexcontrol.cli.common import heartbeat

EXE = [sys.executable, "-m", "flexcontrol.cli.app"]
LINE = re.compile(r"^(?P<label>[\w ]+): still working \((?P<s>\d+) s elapsed\)$")


def _beats(text, label):
    return [ln for ln in text.splitlines() if (m := LINE.match(ln)) and m["label"] == label]


def test_lines_while_the_block_runs_and_none_after(monkeypatch, capsys):
    monkeypatch.setenv("FLEXCONTROL_HEARTBEAT", "0.05")
    with heartbeat("work"):
        time.sleep(0.4)
    after = capsys.readouterr().err
    time.sleep(0.2)
    assert capsys.readouterr().err == ""  # the thread has stopped
    lines = after.splitlines()
    assert 3 <= len(lines) <= 9 and lines == _beats(after, "work"), after
    assert not [t for t in __import__("threading").enumerate() if t.name.startswith("flexcontrol-heartbeat")]


def test_silent_when_disabled_quiet_nested_or_on_a_terminal(monkeypatch, capsys):
    monkeypatch.setenv("FLEXCONTROL_HEARTBEAT", "0")
    with heartbeat("off"):
        time.sleep(0.15)
    assert capsys.readouterr().err == ""
    monkeypatch.setenv("FLEXCONTROL_HEARTBEAT", "0.03")
    monkeypatch.setitem(common._STATE, "quiet", True)
    with heartbeat("quiet"):
        time.sleep(0.15)
    assert capsys.readouterr().err == ""
    monkeypatch.setitem(common._STATE, "quiet", False)
    with heartbeat("outer"):
        with heartbeat("inner"):
            time.sleep(0.15)
    err = capsys.readouterr().err
    assert _beats(err, "outer") and not _beats(err, "inner")

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    term = Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    with heartbeat("tty"):
        time.sleep(0.15)
    assert term.getvalue() == ""


@pytest.mark.parametrize("value", ["-1", "soon", "nan", "inf"])
def test_a_bad_interval_is_a_one_line_error(monkeypatch, capsys, value):
    monkeypatch.setenv("FLEXCONTROL_HEARTBEAT", value)
    with pytest.raises(typer.Exit) as exc:
        with heartbeat("x"):
            pass
    assert exc.value.exit_code == 2
    assert capsys.readouterr().err == (f"error: FLEXCONTROL_HEARTBEAT must be a number of seconds >= 0 "
                                       f"(0: no heartbeat) (got {value!r})\n")


def _env(interval):
    return dict(os.environ, FLEXCONTROL_HEARTBEAT=str(interval))


def test_simulate_in_a_pipe_says_it_is_working_before_its_result(tmp_path):
    r = subprocess.run(EXE + ["simulate", "--controller", "lqr", "--target", "0.2", "0.2", "--duration", "0.2"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300, env=_env(0.1))
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    beats = [i for i, ln in enumerate(lines) if LINE.match(ln)]
    result = lines.index("success: reached t = 0.2 s")
    assert beats and all(LINE.match(lines[i])["label"] == "simulate" for i in beats), r.stderr
    assert max(beats) < result, r.stderr
    assert "still working" not in r.stdout


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    """A short run that builds the compiled model into the cache, so that the signals below meet the
    simulation and not the first compilation (a cold cache compiles for several seconds); returns
    the integration method."""
    method = "dop853"
    subprocess.run(EXE + ["simulate", "--duration", "0.01", "--method", method], capture_output=True, text=True,
                   cwd=tmp_path_factory.mktemp("warm"), env=_env(0), timeout=600)
    return method


@pytest.mark.parametrize("sig,status,last", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, None)])
def test_interruption_is_unchanged(compiled, tmp_path, sig, status, last):
    out, method = tmp_path / "long.npz", compiled
    proc = subprocess.Popen(EXE + ["simulate", "--duration", "500", "--method", method, "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=_env(0.2))
    # signal once the run is under way (a heartbeat at 1 s or later: start-up, which builds the model
    # functions in CasADi, is over; a SIGINT that lands inside CasADi's own handler is consumed there),
    # however long start-up takes
    head, deadline = [], time.monotonic() + 240
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        head.append(line)
        m = LINE.match(line.rstrip("\n"))
        if not line or (m and int(m.group("s")) >= 1):
            break
    proc.send_signal(sig)
    _, rest = proc.communicate(timeout=60)
    err = "".join(head) + rest
    assert proc.returncode == status, err
    lines = err.strip().splitlines()
    assert _beats(err, "simulate") and "Traceback" not in err, err
    if last is not None:
        assert lines[-1] == last, err
    else:
        assert LINE.match(lines[-1]), err  # SIGTERM ends the run without a message
    assert list(tmp_path.iterdir()) == []
