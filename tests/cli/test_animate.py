"""``flexcontrol animate`` draws a trajectory on the plant it was simulated on."""

import numpy as np
import pytest
from conftest import locked, session_folder
from PIL import Image

from flexcontrol.cli.app import main
from flexcontrol.sim.trajectory import Trajectory


@pytest.fixture(scope="module")
def closed_loop(tmp_path_factory):
    """A closed-loop run on simulate's default plant (exact:3, 8 coordinates), read only. Made once
    per test session: under pytest-xdist by the first worker to ask, under a file lock (the file is
    written atomically, so once it exists it is complete)."""
    out = session_folder(tmp_path_factory, "animate-closed-loop") / "f.npz"
    out.parent.mkdir(exist_ok=True)
    with locked(out.parent / "lock"):
        if not out.exists():
            assert main(["--quiet", "simulate", "--controller", "lqr", "--target", "0.2", "0.2", "--duration", "0.2",
                         "--out", str(out), "--json"]) == 0
    return out


def test_animates_a_closed_loop_run_on_its_plant(closed_loop, tmp_path, capsys):
    capsys.readouterr()
    gif = tmp_path / "a.gif"
    assert main(["animate", str(closed_loop), "-o", str(gif), "--fps", "10"]) == 0
    assert capsys.readouterr().err.strip() == f"wrote {gif}"
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 3  # 0, 0.1 and 0.2 s


def test_plant_option_must_match_the_coordinates(closed_loop, tmp_path, capsys):
    gif = tmp_path / "a.gif"
    assert main(["animate", str(closed_loop), "-o", str(gif), "--plant", "exact:2"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"error: trajectory file {str(closed_loop)!r} has 8 coordinates per sample, but --plant 'exact:2' "
                   "(exact, 2+2 modes) has 6")
    assert not gif.exists()
    assert main(["animate", str(closed_loop), "-o", str(gif), "--fps", "5", "--plant", "exact:3"]) == 0
    assert gif.exists()


def _copy(src, dst, *, names, info):
    tr = Trajectory.load(src)
    q, qd = tr.q, tr.qd
    if len(names) > q.shape[1]:  # a ninth coordinate (a fourth mode of link 2), at rest
        q, qd = (np.hstack([a, np.zeros((len(a), 1))]) for a in (q, qd))
    Trajectory(t=tr.t, q=q, qd=qd, u=tr.u, tip=tr.tip, energy=tr.energy, info=info, names=names).save(dst)
    return dst


def test_a_file_without_its_plant_is_refused_in_one_line(closed_loop, tmp_path, capsys):
    src = _copy(closed_loop, tmp_path / "bare.npz", names=tuple(f"q{i}" for i in range(8)), info={})
    gif = tmp_path / "a.gif"
    assert main(["animate", str(src), "-o", str(gif)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: trajectory file {str(src)!r} has 8 coordinates"), lines
    assert "records no plant" in lines[0] and "--plant" in lines[0]
    assert not gif.exists()
    assert main(["animate", str(src), "-o", str(gif), "--fps", "5", "--plant", "exact:3"]) == 0
    assert gif.exists()


def test_unequal_mode_counts_other_than_the_arms_are_refused(closed_loop, tmp_path, capsys):
    names = ("theta1", "theta2", "delta11", "delta12", "delta13", "delta21", "delta22", "delta23", "delta24")
    src = _copy(closed_loop, tmp_path / "3+4.npz", names=names, info={"model": "exact"})
    assert main(["animate", str(src), "-o", str(tmp_path / "a.gif")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "has 9 coordinates per sample (exact model, 3+4 modes)" in lines[0], lines
    assert not (tmp_path / "a.gif").exists()
