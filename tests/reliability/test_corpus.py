"""The bad-input corpus: every parameter file in tests/corpus and every CLI invocation below
must fail with one line naming field, value and reason, exit status 2, no traceback, and no
output file created or overwritten."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexcontrol import InputError, ParameterError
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
    # sizes refused before any allocation (flexcontrol.limits): 8 B x (3 nx + 16) per sample, nx >= 8
    (["simulate", "--duration", "1e5", "--out", "OUT.npz"], "simulation needs 32 GB for 100000001 samples"),
    (["simulate", "--duration", "1", "--dt", "1e-9", "--out", "OUT.npz"], "simulation needs 320 GB for 1000000000 samples"),
    (["simulate", "--duration", "1", "--dt", "1e-300", "--out", "OUT.npz"], "needs more than 2147483646 output samples"),
    (["simulate", "--duration", "1", "--controller", "pd", "--target", "0", "0", "--rate", "1e9", "--out", "OUT.npz"],
     "simulation needs 320 GB for 1000000001 samples"),
    (["simulate", "--duration", "1", "--controller", "pd", "--target", "0.1", "0.1", "--rate", "0.5", "--out", "OUT.npz"],
     "--duration must be a whole number of controller samples at --rate 0.5 Hz (got 1 s, 0.5 samples)"),
    (["simulate", "--duration", "1", "--controller", "pd", "--target", "0", "0", "--rate", "nan", "--out", "OUT.npz"],
     "--rate must be a finite number > 0"),
    (["simulate", "--duration", "1", "--controller", "lmpc", "--target", "0", "0", "--horizon", "99999999999999999999",
      "--out", "OUT.npz"], "--horizon must be a number of samples between 1 and 2147483647 (got 99999999999999999999)"),
    (["simulate", "--duration", "1", "--controller", "lmpc", "--target", "0", "0", "--horizon", "0", "--out", "OUT.npz"],
     "--horizon must be a number of samples between 1"),
    # an empty or blank value is never a default
    (["simulate", "--duration", "1", "--q0", "", "--out", "OUT.npz"], "--q0 must not be empty (got '')"),
    (["simulate", "--duration", "1", "--qd0", " ", "--out", "OUT.npz"], "--qd0 must not be empty (got ' ')"),
    (["simulate", "--duration", "1", "--plant", "", "--out", "OUT.npz"], "--plant must not be empty"),
    (["simulate", "--duration", "1", "--preset", "", "--out", "OUT.npz"], "--preset must not be empty"),
    (["simulate", "--duration", "1", "--params", "", "--out", "OUT.npz"], "--params must be a file"),
    (["simulate", "--duration", "1", "--controller", "", "--target", "0", "0", "--out", "OUT.npz"],
     "--controller must not be empty"),
    (["simulate", "--duration", "1", "--torque", "", "--out", "OUT.npz"], "--torque must not be empty"),
    (["simulate", "--duration", "1", "--torque", " ", "--out", "OUT.npz"], "--torque must not be empty"),
    (["simulate", "--duration", "1", "--method", "", "--out", "OUT.npz"], "--method must not be empty"),
    (["simulate", "--duration", "1", "--plan", "", "--out", "OUT.npz"], "--plan must be a file"),
    (["simulate", "--duration", "1", "--out", ""], "--out must end in .npz or .csv (got '.')"),
    (["simulate", "--duration", "1", "--out", "OUT.npz", "--plot", "OUTdir/none/p.png"], "--plot folder"),
    (["simulate", "--duration", "1", "--plan", "OUT.npz"], "is not an .npz archive (a zip file)"),
    (["plan", "--from", "0.5", "0.5", "--to", "0.1", "0.6", "--duration", "1e6"], "above the memory limit"),
    (["simulate", "--controller", "lmpc", "--target", "0.5", "0.5", "--duration", "1", "--horizon", "100000"],
     "horizon must be an integer between 1 and 2000"),
    (["simulate", "--controller", "nmpc", "--target", "0.5", "0.5", "--duration", "1", "--horizon", "5000"],
     "horizon must be an integer between 1 and 400"),
    (["animate", "OUT.npz", "--out", "OUT.gif"], "trajectory file"),
    (["animate", "OUT.npz", "--out", "OUT.txt"], "--out must end in .gif or .mp4"),
    (["animate", "OUT.npz", "--out", "OUT.gif", "--title", ""], "--title must not be empty"),
    (["animate", "OUT.npz", "--out", "OUT.gif", "--fps", "inf"], "--fps must be a finite number > 0"),
]


def _corpus_argv(args, folder):
    return [a.replace("CORPUS", str(CORPUS)).replace("OUT", str(folder / "OUT")) for a in args]


def _check_refused(folder, message, status, err):
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    assert "Traceback" not in err
    assert (folder / "OUT.npz").read_bytes() == b"keep"
    assert sorted(p.name for p in folder.iterdir()) == ["OUT.npz"]


@pytest.mark.parametrize("args,message", CLI)
def test_cli_corpus(tmp_path, monkeypatch, capsys, args, message):
    # in this process: main() is what the installed command runs (test_cli_corpus_in_a_process_of_its_own
    # runs a sample of the corpus as the real command, for its exit status and stderr)
    from flexcontrol.cli.app import main

    (tmp_path / "OUT.npz").write_bytes(b"keep")  # an existing file must not be overwritten by a failing run
    monkeypatch.chdir(tmp_path)
    status = main(_corpus_argv(args, tmp_path))
    _check_refused(tmp_path, message, status, capsys.readouterr().err)


#: One invocation of each kind of refusal: a bad option value, a size refused before allocating, an
#: empty value and a plan input that is no archive (an animation input:
#: test_animate_refuses_an_empty_trajectory_file_in_a_process_of_its_own; a parameter file and an
#: unknown command: tests/cli/test_cli.py::test_bad_cli_input_in_a_process_of_its_own).
IN_A_PROCESS = [CLI[4], CLI[15], CLI[24], CLI[35]]


@pytest.mark.parametrize("args,message", IN_A_PROCESS)
def test_cli_corpus_in_a_process_of_its_own(tmp_path, args, message):
    (tmp_path / "OUT.npz").write_bytes(b"keep")
    r = subprocess.run([sys.executable, "-m", "flexcontrol.cli.app"] + _corpus_argv(args, tmp_path),
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)
    _check_refused(tmp_path, message, r.returncode, r.stderr)


RESULTS = json.loads((CORPUS / "results" / "expected.json").read_text())


@pytest.mark.parametrize("name", sorted(RESULTS))
def test_results_file_corpus(tmp_path, name):
    from flexcontrol.errors import InputError
    from flexcontrol.studies.framework import load_results

    (tmp_path / "modes").mkdir()
    (tmp_path / "modes" / "results.json").write_bytes((CORPUS / "results" / name).read_bytes())
    with pytest.raises(InputError) as exc:
        load_results(tmp_path, "modes")
    text = str(exc.value)
    assert RESULTS[name] in text and "\n" not in text, text
    assert text.startswith(f"results file {str(tmp_path / 'modes' / 'results.json')!r}")


def _good_arrays(n=5):
    t = np.linspace(0.0, 0.4, n)
    return dict(t=t, q=np.zeros((n, 6)), qd=np.zeros((n, 6)), u=np.zeros((n, 2)), tip=np.ones((n, 2)),
                energy=np.zeros(n))


def _npz(path, **changes):
    arrays = {k: v for k, v in (_good_arrays() | changes).items() if v is not None}
    np.savez(path, **arrays)


def _zip_bytes(path, cut):
    _npz(path)
    data = path.read_bytes()
    path.write_bytes(cut(data))


#: file builders -> the defect named in the one-line error
TRAJECTORIES = {
    "empty.npz": (lambda p: p.write_bytes(b""), "is empty (got 0 bytes)"),
    "text.npz": (lambda p: p.write_text("t,q\n1,2\n"), "is not an .npz archive (a zip file)"),
    "npy.npz": (lambda p: np.save(open(p, "wb"), np.zeros(3)), "is not an .npz archive (a zip file)"),
    "truncated.npz": (lambda p: _zip_bytes(p, lambda b: b[: len(b) // 2]), "is not a complete .npz archive"),
    "flipped.npz": (lambda p: _zip_bytes(p, lambda b: b[:-30] + bytes(30)), "is not a complete .npz archive"),
    "no_arrays.npz": (lambda p: np.savez(p), "lacks arrays of a trajectory (got missing t, q, qd, u, tip, energy)"),
    "no_energy.npz": (lambda p: _npz(p, energy=None), "lacks arrays of a trajectory (got missing energy)"),
    "zero_samples.npz": (lambda p: _npz(p, **_good_arrays(0)), "array t must have shape (n,) with n >= 1"),
    "short_u.npz": (lambda p: _npz(p, u=np.zeros((4, 2))), "array u must have shape (5, 2)"),
    "flat_q.npz": (lambda p: _npz(p, q=np.zeros(5)), "array q must have shape"),
    "nan_q.npz": (lambda p: _npz(p, q=np.r_[np.zeros((3, 6)), np.full((2, 6), np.nan)]),
                  "array q must be finite (got 12 non-finite values, first at sample 3)"),
    "inf_t.npz": (lambda p: _npz(p, t=np.r_[0.0, 0.1, 0.2, 0.3, np.inf]), "array t must be finite"),
    "reversed_t.npz": (lambda p: _npz(p, t=np.linspace(0.4, 0.0, 5)), "time must increase (got t[1] = 0.3 s after t[0] = 0.4 s)"),
    "repeated_t.npz": (lambda p: _npz(p, t=np.r_[0.0, 0.1, 0.1, 0.2, 0.3]), "time must increase"),
    "text_t.npz": (lambda p: _npz(p, t=np.array(list("abcde"))), "array t must hold numbers"),
    "bad_meta.npz": (lambda p: _npz(p, meta=np.array("{oops")), "metadata is not valid JSON (got 'JSONDecodeError"),
    "list_meta.npz": (lambda p: _npz(p, meta=np.array("[1]")), "metadata must be a JSON table (got 'list')"),
    "folder.npz": (lambda p: p.mkdir(), "must be an existing file (got a folder)"),
    "missing.npz": (lambda p: None, "must be an existing file (got no such file)"),
    "empty.csv": (lambda p: p.write_text(""), "is empty (got 0 bytes)"),
    "ragged.csv": (lambda p: p.write_text("# {}\nt,a\n1,2\n3\n"), "cannot be read as a trajectory CSV"),
    "few_columns.csv": (lambda p: p.write_text("# {}\nt,a\n1,2\n3,4\n"), "must have columns t, nq coordinates"),
    "wrong.txt": (lambda p: p.write_text("x"), "must end in .npz or .csv"),
}


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_trajectory_file_corpus(tmp_path, name):
    from flexcontrol import Trajectory
    from flexcontrol.errors import InputError

    build, defect = TRAJECTORIES[name]
    path = tmp_path / name
    build(path)
    with pytest.raises(InputError) as exc:
        Trajectory.load(path)
    text = str(exc.value)
    assert defect in text and "\n" not in text, text
    assert str(path) in text  # the file is named


def test_trajectory_csv_reversed_time(arm, tmp_path):
    from flexcontrol import Trajectory, simulate
    from flexcontrol.errors import InputError

    path = simulate(arm, np.zeros(6), duration=0.01, dt=5e-3).save(tmp_path / "run.csv")
    head, names, *rows = path.read_text().splitlines()
    path.write_text("\n".join([head, names] + rows[::-1]) + "\n")
    with pytest.raises(InputError, match=r"time must increase \(got t\[1\] = 0.005 s after t\[0\] = 0.01 s\)"):
        Trajectory.load(path)


def _check_animate_refused(folder, name, status, err):
    assert status == 2, err
    defect = TRAJECTORIES[name][1]
    assert err.strip() == f"error: trajectory file {name!r} {defect}" or (
        len(err.strip().splitlines()) == 1 and defect in err), err
    assert not (folder / "a.gif").exists()


@pytest.mark.parametrize("name", ["empty.npz", "truncated.npz", "reversed_t.npz"])
def test_animate_refuses_bad_trajectory_files(tmp_path, monkeypatch, capsys, name):
    # an empty archive used to end as "interrupted" with exit 130 (EOFError read as end of input)
    from flexcontrol.cli.app import main

    TRAJECTORIES[name][0](tmp_path / name)
    monkeypatch.chdir(tmp_path)
    status = main(["animate", name, "--out", "a.gif"])
    _check_animate_refused(tmp_path, name, status, capsys.readouterr().err)


def test_animate_refuses_an_empty_trajectory_file_in_a_process_of_its_own(tmp_path):
    TRAJECTORIES["empty.npz"][0](tmp_path / "empty.npz")
    r = subprocess.run([sys.executable, "-m", "flexcontrol.cli.app", "animate", "empty.npz", "--out", "a.gif"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)
    _check_animate_refused(tmp_path, "empty.npz", r.returncode, r.stderr)


def _plan_npz(path, **override):
    import json

    a = {"t": np.arange(4) * 1e-3, "u_ff": np.zeros((4, 2)), "x_ref": np.zeros((4, 12)), "tip_ref": np.zeros((4, 2)),
         "meta": np.array(json.dumps({}))}
    a.update(override)
    np.savez(path, **{k: v for k, v in a.items() if v is not None})


#: Damaged plan files and the defect each one-line error names.
PLANS = {
    "empty.npz": (lambda p: p.write_bytes(b""), "is empty (got '0 bytes')"),
    "text.npz": (lambda p: p.write_text("t,u\n"), "is not an .npz archive (a zip file)"),
    "truncated.npz": (lambda p: (_plan_npz(p), p.write_bytes(p.read_bytes()[:80])), "is not a complete .npz archive"),
    "no_meta.npz": (lambda p: _plan_npz(p, meta=None), "lacks the arrays of a plan (got 'missing meta')"),
    "nan_torque.npz": (lambda p: _plan_npz(p, u_ff=np.full((4, 2), np.nan)), "array u_ff must be finite"),
    "reversed_t.npz": (lambda p: _plan_npz(p, t=np.array([0.0, 2e-3, 1e-3, 3e-3])), "time must increase"),
    "bad_shape.npz": (lambda p: _plan_npz(p, x_ref=np.zeros((3, 12))), "array x_ref must have shape (4, 12)"),
}


@pytest.mark.parametrize("name", sorted(PLANS))
def test_plan_file_corpus(tmp_path, name):
    from flexcontrol.planning import FeedforwardPlan

    build, defect = PLANS[name]
    build(tmp_path / name)
    with pytest.raises(InputError) as err:
        FeedforwardPlan.load(tmp_path / name)
    msg = str(err.value)
    assert msg.startswith(f"plan file {str(tmp_path / name)!r}") and defect in msg and "\n" not in msg, msg


def test_corpus_size():
    # parameter files, CLI invocations, results files and trajectory files
    assert len(EXPECTED) + len(CLI) + len(RESULTS) + len(TRAJECTORIES) + len(PLANS) >= 122


def test_oversized_parameter_file_is_refused_unread(tmp_path):
    # the error line of a huge file used to carry the file's contents
    big = tmp_path / "big.toml"
    big.write_text('name = "' + "x" * 1_000_000 + '"\n')
    with pytest.raises(ParameterError) as exc:
        ArmParameters.from_file(big)
    assert str(exc.value) == (f"params is 1000010 bytes, larger than a parameter file can be (1000000 bytes) "
                              f"(got {str(big)!r})")
