import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexcontrol.cli.app import main

EXE = [sys.executable, "-m", "flexcontrol.cli.app"]


def run(args, cwd=None):
    return subprocess.run(EXE + args, capture_output=True, text=True, cwd=cwd, timeout=300)


def test_params_round_trip(tmp_path, capsys):
    assert main(["params"]) == 0
    text = capsys.readouterr().out
    f = tmp_path / "arm.toml"
    f.write_text(text)
    assert main(["modes", "--params", str(f), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert main(["modes", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == data


def test_modes_json_schema(capsys):
    assert main(["modes", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [lk["link"] for lk in data["links"]] == [1, 2]
    m = data["links"][1]["modes"][1]
    assert set(m) == {"mode", "frequency_hz", "omega_rad_s", "phi_e", "dphi_e", "v", "w"}
    assert round(m["frequency_hz"], 2) == 15.91


def test_simulate_writes_npz_and_plot(tmp_path, capsys):
    out, png = tmp_path / "r.npz", tmp_path / "r.png"
    assert main(["simulate", "--duration", "0.5", "--torque", "pulse:0.1,0,0.2", "--out", str(out),
                 "--plot", str(png), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["success"] is True
    with np.load(out, allow_pickle=False) as z:
        assert set(["t", "q", "qd", "u", "tip", "energy"]) <= set(z.files)
        assert z["q"].shape == (501, 6)
    assert png.stat().st_size > 1000


BAD = [
    (["simulate", "--duration", "-1", "--out", "X.npz"], "duration must be a finite number > 0"),
    (["simulate", "--duration", "1", "--torque", "pulse:a,b,c", "--out", "X.npz"], "torque"),
    (["simulate", "--duration", "1", "--q0", "1 2 3", "--out", "X.npz"], "--q0 must be 2 or 6"),
    (["simulate", "--duration", "1", "--out", "X.txt"], "--out must end in .npz or .csv"),
    (["simulate", "--duration", "1", "--method", "euler", "--out", "X.npz"], "method is not an integrator"),
    (["simulate", "--duration", "abc", "--out", "X.npz"], "duration"),
    (["simulate", "--duration", "1", "--params", "missing.toml", "--out", "X.npz"], "cannot be read"),
    (["simulate", "--duration", "1", "--q0", "0 0 1 0 0 0", "--out", "X.npz"], None),
    (["modes", "--preset", "nope"], "preset is not a known preset"),
    (["modes", "--params", "bad.toml"], "is not valid TOML"),
    (["modes", "--params", "neg.toml"], "link2.flexural_rigidity must be > 0"),
    (["nonsense"], "No such command"),
]


def _bad_files(folder):
    (folder / "bad.toml").write_text("x = = 1")
    from flexcontrol.model.parameters import ArmParameters

    text = ArmParameters.from_preset().to_toml()
    i = text.index("[link2]")
    (folder / "neg.toml").write_text(text[:i] + text[i:].replace("flexural_rigidity = 1.0", "flexural_rigidity = -2.0", 1))


def _check_refused(folder, message, status, err):
    if message is None:  # a run that starts outside the model's validity: status 1, file with the one state
        assert status == 1 and "deflection" in err
        return
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    assert "Traceback" not in err
    assert not (folder / "X.npz").exists() and not (folder / "X.txt").exists()
    assert sorted(p.name for p in folder.iterdir()) == ["bad.toml", "neg.toml"]


@pytest.mark.parametrize("args,message", BAD)
def test_bad_cli_input(tmp_path, monkeypatch, capsys, args, message):
    # in this process: main() is what the installed command runs (the cases below run it in a
    # process of its own, for the exit status and stderr of the real command)
    _bad_files(tmp_path)
    monkeypatch.chdir(tmp_path)
    status = main(args)
    _check_refused(tmp_path, message, status, capsys.readouterr().err)


@pytest.mark.parametrize("args,message", [BAD[9], BAD[11]])
def test_bad_cli_input_in_a_process_of_its_own(tmp_path, args, message):
    _bad_files(tmp_path)
    r = run(args, cwd=tmp_path)
    _check_refused(tmp_path, message, r.returncode, r.stderr)


def test_help_everywhere(capsys):
    for cmd in ([], ["params"], ["modes"], ["simulate"]):
        assert main(cmd + ["--help"]) == 0
        assert "Usage" in capsys.readouterr().out
    r = run(["--help"])  # and the installed command, in a process of its own
    assert r.returncode == 0 and "Usage" in r.stdout


def test_ctrl_c_exits_130_without_output(tmp_path):
    import os
    import re
    import signal
    import time

    out = tmp_path / "long.npz"
    proc = subprocess.Popen(EXE + ["simulate", "--duration", "500", "--method", "bdf", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            env=dict(os.environ, FLEXCONTROL_HEARTBEAT="0.2"))
    # Ctrl-C once the run is under way: a heartbeat at 1 s or later (start-up, which builds the model
    # functions in CasADi, is over), however long start-up takes on a loaded machine
    beat = re.compile(r"^simulate: still working \((\d+) s elapsed\)$")
    head, deadline = [], time.monotonic() + 240
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        head.append(line)
        m = beat.match(line.rstrip("\n"))
        if not line or (m and int(m.group(1)) >= 1):
            break
    proc.send_signal(signal.SIGINT)
    _, rest = proc.communicate(timeout=60)
    err = "".join(head) + rest
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "interrupted" and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args", [
    ["--controller", "dlqr", "--target", "0.2", "0.5", "--q0", "0 0.3", "--duration", "1.5"],
    ["--controller", "pd", "--target", "0.1", "0.1", "--duration", "1"],
    ["--controller", "lmpc", "--target", "0.2", "0.2", "--duration", "0.5", "--horizon", "10", "--torque-limit", "1", "0.5"],
])
def test_simulate_with_controllers_strict_json(tmp_path, monkeypatch, capsys, args):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "cl.npz"
    status = main(["simulate"] + args + ["--out", str(out), "--json"])
    std = capsys.readouterr()
    assert status == 0, std.err
    data = json.loads(std.out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert data["success"] is True and out.exists()
    if "--torque-limit" in args:
        with np.load(out, allow_pickle=False) as z:
            assert np.all(np.abs(z["u"]) <= np.array([1.0, 0.5]))


def test_plan_then_simulate_plan(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    plan = tmp_path / "p.npz"
    status = main(["plan", "--from", "0.2828", "0.2828", "--to", "0.5657", "0.5657", "--duration", "1.5",
                   "--out", str(plan)])
    assert status == 0, capsys.readouterr().err
    capsys.readouterr()
    status = main(["simulate", "--plan", str(plan), "--controller", "lqr", "--json"])
    std = capsys.readouterr()
    assert status == 0, std.err
    data = json.loads(std.out)
    # inversion + LQR on the benchmark move: sub-millimetre tip tracking (target <= 1 mm residual)
    err = data["tracking"]
    assert err["tip_rms_move_m"] < 1e-3 and err["residual_vibration_m"] < 1e-3
    assert main(["simulate", "--plan", str(plan), "--controller", "lqg"]) == 2
    assert "must be 'lqr' or 'pd'" in capsys.readouterr().err


@pytest.mark.parametrize("args,message", [
    (["--controller", "lqr", "--target", "0.5", "0.5", "--duration", "0.2", "--horizon", "10"],
     "horizon does not apply to controller 'lqr'"),
    (["--controller", "pd", "--target", "0.5", "0.5", "--duration", "0.2", "--torque", "const:1,0"],
     "--torque does not apply to --controller pd"),
    (["--duration", "0.2", "--rate", "100"], "--rate does not apply to open loop"),
    (["--duration", "0.2", "--target", "1", "1"], "--target does not apply to open loop"),
    (["--controller", "lqr", "--target", "0.5", "0.5", "--duration", "0.2", "--plant", ""], "plant"),
])
def test_options_that_do_not_apply_are_refused(tmp_path, monkeypatch, capsys, args, message):
    monkeypatch.chdir(tmp_path)
    status = main(["simulate"] + args + ["--out", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_torque_limit_saturates_a_linear_design(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "s.npz"
    status = main(["simulate", "--controller", "lqr", "--target", "0.5", "0.5", "--duration", "1", "--torque-limit",
                   "0.3", "0.15", "--out", str(out)])
    assert status == 0, capsys.readouterr().err
    with np.load(out, allow_pickle=False) as z:
        peak = np.abs(z["u"]).max(axis=0)
    # saturation is exact: the recorded torque is the applied, clipped one (no tolerance needed beyond round-off)
    assert peak[0] <= 0.3 + 1e-12 and peak[1] <= 0.15 + 1e-12
    assert peak[0] > 0.29  # the limit is reached on this step, so the test would see a missing clip


def test_open_loop_plot_without_out(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    status = main(["simulate", "--duration", "0.2", "--torque", "const:0.1,0", "--plot", str(tmp_path / "p.png")])
    assert status == 0, capsys.readouterr().err
    assert (tmp_path / "p.png").stat().st_size > 1000


def test_design_reports_the_check_plant_beside_the_design_model(capsys):
    status = main(["design", "lqr", "--target", "0.2", "1.0", "--json"])
    std = capsys.readouterr()
    assert status == 0, std.err
    c = json.loads(std.out)["check_plant"]
    assert c["analysed"] and c["modes_per_link"] == 5 and c["damping"] == 0.0
    assert set(c["spectral_radius"]) == {"1x1", "1.5x1", "1x1.5"}
    assert c["stable"] == (max(c["spectral_radius"].values()) < 1 + 1e-9)
    assert main(["design", "lqr", "--target", "0.2", "1.0"]) == 0
    text = capsys.readouterr().out
    assert "margins on the design model, tau1" in text and "on the check plant (5 modes per link, undamped" in text
