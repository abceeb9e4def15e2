"""Reliability, round three: outputs that never destroy inputs or leave partial trees, bounded
reads, every check before any work, and no internal errors. Each case ends in one line
``error: ...`` with exit status 2 (or the right result), quickly."""

import errno
import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from flexcontrol.checks import MAX_JSON_DEPTH, json_text
from conftest import one_error_line
from flexcontrol.cli.app import main
from flexcontrol.errors import InputError
from flexcontrol.limits import memory_budget

NESTED = "[" * 100_000 + "]" * 100_000  # deep enough to exhaust the parser's recursion


@pytest.fixture(scope="module")
def trajectory(tmp_path_factory):
    path = tmp_path_factory.mktemp("traj") / "t.npz"
    assert main(["--quiet", "simulate", "--duration", "0.05", "--out", str(path)]) == 0
    return path


# ------------------------------------------------------------------ bounded JSON everywhere
def test_json_depth_is_refused_before_parsing_and_strings_do_not_count():
    with pytest.raises(InputError, match=f"must nest JSON at most {MAX_JSON_DEPTH} levels deep"):
        json_text("x", NESTED)
    assert json_text("x", json.dumps({"a": "[" * 1000})) == {"a": "[" * 1000}
    assert json_text("x", "[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH, kind=None) is not None


def test_deeply_nested_trajectory_metadata_is_one_error_line(trajectory, tmp_path, capsys):
    with np.load(trajectory) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["meta"] = np.array(NESTED)
    bad = tmp_path / "nested.npz"
    np.savez(bad, **arrays)
    assert main(["animate", str(bad), "--out", str(tmp_path / "a.gif")]) == 2
    assert "metadata must nest JSON at most" in one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "a.gif").exists()


def test_trajectory_metadata_of_raw_bytes_is_one_error_line(trajectory, tmp_path, capsys):
    with np.load(trajectory) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["meta"] = np.frombuffer(b"\x00\x01garbage", dtype=np.uint8)
    bad = tmp_path / "bytes.npz"
    np.savez(bad, **arrays)
    assert main(["animate", str(bad), "--out", str(tmp_path / "a.gif")]) == 2
    assert "must hold its metadata as one JSON text" in one_error_line(capsys.readouterr().err)


@pytest.fixture()
def results_dir(quick_study, tmp_path):
    """A copy of a results folder with one study's stored results, written by the study itself (its
    quick run, shared by the test session)."""
    import shutil

    stored, _ = quick_study("open-loop-response")
    return Path(shutil.copytree(stored, tmp_path / "results", ignore=shutil.ignore_patterns(".complete")))


def test_deeply_nested_results_and_timing_files_name_the_file(results_dir, tmp_path, capsys):
    (timing,) = results_dir.glob("*/timing.json")
    timing.write_text(NESTED)
    assert main(["report", "--results", str(results_dir), "-o", str(tmp_path / "r.pdf")]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "timing file" in line and "must nest JSON" in line
    (res,) = results_dir.glob("*/results.json")
    res.write_text(NESTED)
    assert main(["report", "--results", str(results_dir), "-o", str(tmp_path / "r.pdf")]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "results file" in line and "must nest JSON" in line
    assert not (tmp_path / "r.pdf").exists()


@pytest.mark.parametrize("field, value", [("wall_time_s", "fast"), ("wall_time_s", -1), ("finished", 7)])
def test_a_timing_file_with_wrong_types_names_its_field(results_dir, tmp_path, capsys, field, value):
    (timing,) = results_dir.glob("*/timing.json")
    doc = json.loads(timing.read_text())
    doc[field] = value
    timing.write_text(json.dumps(doc))
    assert main(["report", "--results", str(results_dir), "-o", str(tmp_path / "r.pdf")]) == 2
    assert f"timing.json' {field} must be" in one_error_line(capsys.readouterr().err)


def test_results_with_an_absurd_arm_are_a_parameter_error(results_dir, tmp_path, capsys):
    (res,) = results_dir.glob("*/results.json")
    doc = json.loads(res.read_text())
    doc["arm"]["parameters"]["link1"]["length"] = 1e300
    res.write_text(json.dumps(doc))
    assert main(["report", "--results", str(results_dir), "-o", str(tmp_path / "r.pdf")]) == 2
    assert "link1.length must lie between" in one_error_line(capsys.readouterr().err)


# ------------------------------------------------------------------ every check before any work
@pytest.mark.parametrize("args, expected", [
    (["simulate", "--duration", "0.1", "--out", "OUT/o.NPZ"], "--out must end in .npz or .csv (got "),
    (["design", "lqr", "--plot", "OUT/missing/x.png"], "--plot folder"),
    (["export", "fmu", "--out", "OUT/missing/a.fmu"], "--out folder"),
    (["export", "mpc", "lmpc", "--out", "OUT/missing/code"], "--out folder"),
    (["report", "-o", "OUT/missing/r.pdf"], "-o folder"),
    (["plan", "--from", "0.5", "0.5", "--to", "0.45", "0.55", "--duration", "0.5", "--out", "OUT/missing/p.npz"],
     "--out folder"),
    (["plan", "--from", "0.5", "0.5", "--to", "0.45", "0.55", "--duration", "0.5", "--plot", "OUT/missing/p.png"],
     "--plot folder"),
    (["plan", "--from", "0.5", "0.5", "--to", "0.45", "0.55", "--duration", "0.5", "--out", "OUT/p.NPZ"],
     "--out must end in .npz (got "),
    (["simulate", "--duration", "1e9", "--controller", "lqg", "--target", "0.1", "0.1", "--out", "OUT/o.npz"],
     "more than 2147483646 output samples (duration 1e+09 s at 10 Hz or more)"),
])
def test_outputs_are_checked_before_any_work_and_no_folder_is_created(args, expected, tmp_path, capsys):
    args = [a.replace("OUT", str(tmp_path)) for a in args]
    started = time.perf_counter()
    assert main(args) == 2
    assert expected in one_error_line(capsys.readouterr().err)
    assert time.perf_counter() - started < 5.0  # refused up front, not after a design or a run
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.parametrize("text", ["0.5", "100", "1023B"])
def test_a_memory_budget_below_a_kilobyte_is_refused_not_read_as_zero(monkeypatch, text):
    monkeypatch.setenv("FLEXCONTROL_MAX_MEMORY", text)
    with pytest.raises(InputError, match="FLEXCONTROL_MAX_MEMORY must be at least 1K bytes"):
        memory_budget()
    monkeypatch.setenv("FLEXCONTROL_MAX_MEMORY", "0.5G")
    assert memory_budget() == 2 ** 29


# ------------------------------------------------------------------ outputs: all or nothing
def _fill_disk_after(monkeypatch, n_files):
    """Make the n-th and later file writes of an MPC export fail as on a full disk."""
    import builtins

    real_open, count = builtins.open, [0]

    def fake_open(file, mode="r", *args, **kwargs):
        if any(m in mode for m in "wax") and ".code." in str(file):
            count[0] += 1
            if count[0] >= n_files:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(file))
        return real_open(file, mode, *args, **kwargs)
    monkeypatch.setattr(builtins, "open", fake_open)


def test_a_full_disk_during_an_mpc_export_leaves_no_partial_tree(tmp_path, monkeypatch, capsys):
    _fill_disk_after(monkeypatch, 3)
    assert main(["export", "mpc", "lmpc", "--out", str(tmp_path / "code")]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "No space left on device" in line and "nothing was written" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_a_full_disk_while_replacing_an_export_keeps_the_old_project(tmp_path, monkeypatch, capsys):
    out = tmp_path / "code"
    out.mkdir()
    (out / "mine.txt").write_text("kept")
    _fill_disk_after(monkeypatch, 3)
    assert main(["export", "mpc", "lmpc", "--out", str(out)]) == 2
    assert "the existing project is unchanged" in one_error_line(capsys.readouterr().err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["code"]
    assert [p.name for p in out.iterdir()] == ["mine.txt"]


# ------------------------------------------------------------------ value objects stay values
def test_the_modes_of_an_arm_cannot_be_altered_in_place():
    import flexcontrol as fc

    arm = fc.Arm.from_preset()
    before = arm.modes[0].omega.copy()
    with pytest.raises(ValueError, match="read-only"):
        arm.modes[0].omega[0] = 1.0
    np.testing.assert_array_equal(arm.modes[0].omega, before)


# ------------------------------------------------------------------ plan files: the outcome is read
def _with_meta(plan_file, path, **changes):
    with np.load(plan_file, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta.update(changes)
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    return path


def test_a_plan_marked_not_converged_replays_with_a_warning(plan_file, tmp_path):
    from flexcontrol.errors import FlexcontrolWarning
    from flexcontrol.planning import FeedforwardPlan

    bad = _with_meta(plan_file, tmp_path / "nc.npz", success=False, status="not-converged",
                     message="iteration limit reached")
    with pytest.warns(FlexcontrolWarning, match="is marked 'not-converged' .iteration limit reached.: it is replayed"):
        plan = FeedforwardPlan.load(bad)
    assert plan.status == "not-converged"


@pytest.mark.parametrize("key, value", [("success", "yes"), ("status", 1), ("message", ["x"])])
def test_plan_outcome_metadata_of_the_wrong_type_is_refused(plan_file, tmp_path, capsys, key, value):
    bad = _with_meta(plan_file, tmp_path / "bad.npz", **{key: value})
    assert main(["simulate", "--plan", str(bad), "--controller", "none", "--out", str(tmp_path / "o.npz")]) == 2
    assert f"metadata {key} must be a" in one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "o.npz").exists()
