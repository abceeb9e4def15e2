"""Tests of flexcontrol.viz.animation and the ``animate`` command."""

import numpy as np
import pytest
import typer
from PIL import Image
from typer.testing import CliRunner

from flexcontrol import simulate
from flexcontrol.viz.animation import animate, frame_times
from flexcontrol.cli.animate import register
from flexcontrol.errors import InputError


@pytest.fixture(scope="module")
def trajectory(arm):
    return simulate(arm, np.zeros(arm.nq), duration=0.4, torque="pulse:0.2,0.05,0.2")


@pytest.fixture(scope="module")
def app():
    a = typer.Typer(add_completion=False, pretty_exceptions_enable=False)

    @a.callback()
    def _root():
        pass

    register(a)
    return a


def test_gif_has_one_frame_per_sample_time(arm, trajectory, tmp_path):
    out = animate(arm, trajectory, tmp_path / "arm.gif", fps=10, speed=1.0)
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == len(frame_times(trajectory.t, fps=10)) == 5  # 0, 0.1, ..., 0.4 s
        frames = []
        for k in (0, im.n_frames - 1):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=float))
    # the arm moves: first and last frames differ
    assert np.abs(frames[0] - frames[1]).max() > 0
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_speed_scales_frame_count(trajectory):
    slow = frame_times(trajectory.t, fps=20, speed=0.5)
    fast = frame_times(trajectory.t, fps=20, speed=2.0)
    assert slow[0] == fast[0] == 0.0 and slow[-1] == fast[-1] == pytest.approx(0.4)
    assert len(slow) == 17 and len(fast) == 5  # 0.4 s at 40 and at 10 frames per second of motion


@pytest.mark.parametrize("name", ["arm.avi", "arm.png", "arm"])
def test_bad_format_is_input_error(arm, trajectory, tmp_path, name):
    with pytest.raises(InputError, match="format"):
        animate(arm, trajectory, tmp_path / name)
    assert not list(tmp_path.iterdir())


def test_mp4_without_ffmpeg_names_the_format(arm, trajectory, tmp_path, monkeypatch):
    import shutil

    monkeypatch.setattr(shutil, "which", lambda name, *a, **k: None)
    with pytest.raises(InputError, match="MP4.*ffmpeg"):
        animate(arm, trajectory, tmp_path / "arm.mp4")
    assert not list(tmp_path.iterdir())


def test_bad_options_and_wrong_arm(arm, trajectory, tmp_path):
    with pytest.raises(InputError, match="fps"):
        animate(arm, trajectory, tmp_path / "a.gif", fps=0)
    with pytest.raises(InputError, match="speed"):
        animate(arm, trajectory, tmp_path / "a.gif", speed=float("nan"))
    import dataclasses

    from flexcontrol import Arm

    p = arm.parameters
    arm3 = Arm(dataclasses.replace(p, link1=dataclasses.replace(p.link1, modes=3, damping=())))
    with pytest.raises(InputError, match="coordinates"):
        animate(arm3, trajectory, tmp_path / "a.gif")
    assert not list(tmp_path.iterdir())


def test_cli_writes_gif(app, trajectory, tmp_path):
    src = trajectory.save(tmp_path / "run.npz")
    out = tmp_path / "run.gif"
    res = CliRunner().invoke(app, ["animate", str(src), "-o", str(out), "--fps", "10", "--speed", "2"])
    assert res.exit_code == 0, res.output
    with Image.open(out) as im:
        assert im.n_frames > 1


def test_cli_errors_are_one_line(app, trajectory, tmp_path):
    src = trajectory.save(tmp_path / "run.npz")
    runner = CliRunner()
    for args in (["-o", str(tmp_path / "run.avi")], ["-o", str(tmp_path / "x.gif"), "--fps", "-1"]):
        res = runner.invoke(app, ["animate", str(src), *args])
        assert res.exit_code == 2
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    res = runner.invoke(app, ["animate", str(tmp_path / "missing.npz"), "-o", str(tmp_path / "x.gif")])
    assert res.exit_code == 2 and res.output.startswith("error: ")
    assert not list(tmp_path.glob("*.gif")) and not list(tmp_path.glob("*.avi"))
