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


@pytest.mark.parametrize("args,message", BAD)
def test_bad_cli_input(tmp_path, args, message):
    (tmp_path / "bad.toml").write_text("x = = 1")
    from flexcontrol.model.parameters import ArmParameters

    text = ArmParameters.from_preset().to_toml()
    i = text.index("[link2]")
    (tmp_path / "neg.toml").write_text(text[:i] + text[i:].replace("flexural_rigidity = 1.0", "flexural_rigidity = -2.0", 1))
    r = run(args, cwd=tmp_path)
    if message is None:  # a run that starts outside the model's validity: status 1, file with the one state
        assert r.returncode == 1 and "deflection" in r.stderr
        return
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "X.npz").exists() and not (tmp_path / "X.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "neg.toml"]


def test_help_everywhere():
    for cmd in ([], ["params"], ["modes"], ["simulate"]):
        r = run(cmd + ["--help"])
        assert r.returncode == 0 and "Usage" in r.stdout


def test_ctrl_c_exits_130_without_output(tmp_path):
    import signal
    import time

    out = tmp_path / "long.npz"
    proc = subprocess.Popen(EXE + ["simulate", "--duration", "500", "--method", "bdf", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    time.sleep(4.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "interrupted" and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args", [
    ["--controller", "dlqr", "--target", "0.2", "0.5", "--q0", "0 0.3", "--duration", "1.5"],
    ["--controller", "pd", "--target", "0.1", "0.1", "--duration", "1"],
    ["--controller", "lmpc", "--target", "0.2", "0.2", "--duration", "0.5", "--horizon", "10", "--torque-limit", "1", "0.5"],
])
def test_simulate_with_controllers_strict_json(tmp_path, args):
    out = tmp_path / "cl.npz"
    r = run(["simulate"] + args + ["--out", str(out), "--json"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert data["success"] is True and out.exists()
    if "--torque-limit" in args:
        with np.load(out, allow_pickle=False) as z:
            assert np.all(np.abs(z["u"]) <= np.array([1.0, 0.5]))


def test_plan_then_simulate_plan(tmp_path):
    plan = tmp_path / "p.npz"
    r = run(["plan", "--from", "0.2828", "0.2828", "--to", "0.5657", "0.5657", "--duration", "1.5", "--out", str(plan)],
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = run(["simulate", "--plan", str(plan), "--controller", "lqr", "--json"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    # inversion + LQR on the benchmark move: sub-millimetre tip tracking (target <= 1 mm residual)
    err = data["tracking"]
    assert err["tip_rms_move_m"] < 1e-3 and err["residual_vibration_m"] < 1e-3
    r = run(["simulate", "--plan", str(plan), "--controller", "lqg"], cwd=tmp_path)
    assert r.returncode == 2 and "must be 'lqr' or 'pd'" in r.stderr


@pytest.mark.parametrize("args,message", [
    (["--controller", "lqr", "--target", "0.5", "0.5", "--duration", "0.2", "--horizon", "10"],
     "horizon does not apply to controller 'lqr'"),
    (["--controller", "pd", "--target", "0.5", "0.5", "--duration", "0.2", "--torque", "const:1,0"],
     "--torque does not apply to --controller pd"),
    (["--duration", "0.2", "--rate", "100"], "--rate does not apply to open loop"),
    (["--duration", "0.2", "--target", "1", "1"], "--target does not apply to open loop"),
    (["--controller", "lqr", "--target", "0.5", "0.5", "--duration", "0.2", "--plant", ""], "plant"),
])
def test_options_that_do_not_apply_are_refused(tmp_path, args, message):
    r = run(["simulate"] + args + ["--out", str(tmp_path / "x.npz")], cwd=tmp_path)
    assert r.returncode == 2 and message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_torque_limit_saturates_a_linear_design(tmp_path):
    out = tmp_path / "s.npz"
    r = run(["simulate", "--controller", "lqr", "--target", "0.5", "0.5", "--duration", "1", "--torque-limit", "0.3",
             "0.15", "--out", str(out)], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    with np.load(out, allow_pickle=False) as z:
        peak = np.abs(z["u"]).max(axis=0)
    # saturation is exact: the recorded torque is the applied, clipped one (no tolerance needed beyond round-off)
    assert peak[0] <= 0.3 + 1e-12 and peak[1] <= 0.15 + 1e-12
    assert peak[0] > 0.29  # the limit is reached on this step, so the test would see a missing clip


def test_open_loop_plot_without_out(tmp_path):
    r = run(["simulate", "--duration", "0.2", "--torque", "const:0.1,0", "--plot", str(tmp_path / "p.png")], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "p.png").stat().st_size > 1000


def test_design_reports_the_check_plant_beside_the_design_model():
    r = run(["design", "lqr", "--target", "0.2", "1.0", "--json"])
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)["check_plant"]
    assert c["analysed"] and c["modes_per_link"] == 5 and c["damping"] == 0.0
    assert set(c["spectral_radius"]) == {"1x1", "1.5x1", "1x1.5"}
    assert c["stable"] == (max(c["spectral_radius"].values()) < 1 + 1e-9)
    text = run(["design", "lqr", "--target", "0.2", "1.0"]).stdout
    assert "margins on the design model, tau1" in text and "on the check plant (5 modes per link, undamped" in text
