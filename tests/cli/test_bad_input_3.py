"""Bad input, round 3: each case ends in one line ``error: ...`` with exit status 2, quickly, and
leaves its input files as they were."""

import dataclasses
import hashlib
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from conftest import one_error_line
from flexcontrol.cli.app import main
from flexcontrol.cli.common import MAX_MESSAGE, error_line
from flexcontrol.errors import InputError, ParameterError
from flexcontrol.model.parameters import ArmParameters, Link
from flexcontrol.planning import FeedforwardPlan

EXE = [sys.executable, "-m", "flexcontrol.cli.app"]


def run(args, cwd, timeout=60):
    return subprocess.run(EXE + args, capture_output=True, text=True, cwd=cwd, timeout=timeout)


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def variant(plan_file, path, **arrays):
    with np.load(plan_file, allow_pickle=False) as z:
        a = {k: z[k] for k in z.files}
    a.update(arrays)
    np.savez(path, **a)
    return path


# ------------------------------------------------------------------ outputs onto inputs
def test_out_onto_its_own_plan_is_refused_and_the_plan_kept(plan_file, tmp_path, capsys):
    p = tmp_path / "p1.npz"
    p.write_bytes(plan_file.read_bytes())
    before = digest(p)
    assert main(["simulate", "--plan", str(p), "--controller", "none", "--out", str(p)]) == 2
    assert "--out" in one_error_line(capsys.readouterr().err) and digest(p) == before


def test_out_onto_its_own_torque_csv_is_refused_and_the_csv_kept(tmp_path, capsys):
    u = tmp_path / "u.csv"
    u.write_text("0,0.01,0\n1,0.01,0\n")  # a valid table: only the clash refuses it
    before = digest(u)
    assert main(["simulate", "--duration", "1", "--torque", f"csv:{u}", "--out", str(u)]) == 2
    assert "is the --torque csv input file" in one_error_line(capsys.readouterr().err) and digest(u) == before


def test_out_through_a_link_onto_its_input_is_refused(plan_file, tmp_path, capsys):
    p = tmp_path / "p.npz"
    p.write_bytes(plan_file.read_bytes())
    (tmp_path / "link.npz").symlink_to(p)
    assert main(["simulate", "--plan", str(p), "--controller", "none", "--out", str(tmp_path / "link.npz")]) == 2
    assert "--plan input file" in one_error_line(capsys.readouterr().err)


# ------------------------------------------------------------------ special files
def _unblock_after(path, thread, seconds=10.0):
    """Let a reader blocked on the named pipe ``path`` go (EOF), if it is still blocked."""
    thread.join(seconds)
    if thread.is_alive():
        fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
        os.close(fd)
        thread.join(5)
        return False
    return True


def test_a_named_pipe_as_torque_csv_is_refused_quickly(tmp_path):
    os.mkfifo(tmp_path / "f.csv")
    r = run(["simulate", "--duration", "1", "--torque", "csv:f.csv"], cwd=tmp_path, timeout=30)
    assert r.returncode == 2
    assert "must be a regular file, not a named pipe" in one_error_line(r.stderr)


def test_a_device_as_torque_csv_is_refused_without_reading_it(tmp_path):
    (tmp_path / "z.csv").symlink_to("/dev/zero")
    r = run(["simulate", "--duration", "1", "--torque", "csv:z.csv"], cwd=tmp_path, timeout=30)
    assert r.returncode == 2 and "not a character device" in one_error_line(r.stderr)


@pytest.mark.parametrize("kind", ["params", "plan"])
def test_the_loaders_refuse_a_named_pipe_without_opening_it(tmp_path, kind):
    fifo = tmp_path / ("f.toml" if kind == "params" else "f.npz")
    os.mkfifo(fifo)
    load = ArmParameters.from_file if kind == "params" else FeedforwardPlan.load
    caught = []

    def read():
        try:
            load(fifo)
        except (ParameterError, InputError) as err:
            caught.append(err)

    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    assert _unblock_after(fifo, thread), f"{kind} loader blocked on a named pipe"
    assert len(caught) == 1 and "not a named pipe" in str(caught[0])


# ------------------------------------------------------------------ absurd magnitudes
@pytest.mark.parametrize("value", ["1e300", "1e-300"])
def test_absurd_link_length_is_a_parameter_error(tmp_path, capsys, value):
    assert main(["params"]) == 0
    text = capsys.readouterr().out.replace("length = 0.5", f"length = {value}", 1)
    with pytest.raises(ParameterError, match=r"link1\.length must lie between 1e-12 and 1e\+12"):
        ArmParameters.from_toml(text)
    f = tmp_path / "arm.toml"
    f.write_text(text)
    assert main(["modes", "--params", str(f)]) == 2
    assert "link1.length" in one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize("field,value", [("length", 1e300), ("density", 1e-300), ("flexural_rigidity", 1e13)])
def test_a_link_out_of_range_is_refused_by_the_value_object(field, value):
    base = ArmParameters.from_preset().link1
    with pytest.raises(ParameterError, match=f"^{field} must lie between"):
        dataclasses.replace(base, **{field: value})


def test_hub_and_payload_magnitudes_are_bounded_but_zero_stays_allowed():
    p = ArmParameters.from_preset()
    with pytest.raises(ParameterError, match="mass must lie between"):
        dataclasses.replace(p.payload, mass=1e300)
    assert dataclasses.replace(p.payload, mass=0.0, inertia=0.0).mass == 0.0
    assert Link(length=1e-3, density=1e-3, flexural_rigidity=1e-6).joint_inertia > 0


# ------------------------------------------------------------------ plan files
def test_deeply_nested_plan_metadata_is_refused(plan_file, tmp_path, capsys):
    deep = variant(plan_file, tmp_path / "deep.npz", meta=np.array("[" * 100000 + "]" * 100000))
    with pytest.raises(InputError, match="metadata nested deeper than"):
        FeedforwardPlan.load(deep)
    assert main(["simulate", "--plan", str(deep)]) == 2
    assert "nested deeper" in one_error_line(capsys.readouterr().err)


def test_plan_metadata_that_is_not_a_table_of_times_is_refused(plan_file, tmp_path):
    with pytest.raises(InputError, match="as a JSON table"):
        FeedforwardPlan.load(variant(plan_file, tmp_path / "list.npz", meta=np.array("[1, 2]")))
    with np.load(plan_file, allow_pickle=False) as z:
        meta = str(z["meta"]).replace('"t_post": ', '"t_post": "soon", "x": ', 1)
    with pytest.raises(InputError, match="metadata t_post must be a time"):
        FeedforwardPlan.load(variant(plan_file, tmp_path / "t.npz", meta=np.array(meta)))


def test_a_plan_with_a_non_uniform_grid_is_refused(plan_file, tmp_path, capsys):
    with np.load(plan_file) as z:
        t = z["t"].copy()
    n = len(t) // 2
    t[n:] = t[n:] * 3 - 2 * t[n]
    bad = variant(plan_file, tmp_path / "nonuni.npz", t=t)
    with pytest.raises(InputError, match="time grid must be uniform"):
        FeedforwardPlan.load(bad)
    out = tmp_path / "o.npz"
    assert main(["simulate", "--plan", str(bad), "--out", str(out)]) == 2
    assert "uniform" in one_error_line(capsys.readouterr().err) and not out.exists()


def test_a_plan_that_does_not_start_at_zero_is_refused(plan_file, tmp_path, capsys):
    with np.load(plan_file) as z:
        t = z["t"] + 1e6
    bad = variant(plan_file, tmp_path / "shifted.npz", t=t)
    with pytest.raises(InputError, match="time grid must start at 0 s"):
        FeedforwardPlan.load(bad)
    out = tmp_path / "o.npz"
    assert main(["simulate", "--plan", str(bad), "--out", str(out)]) == 2
    assert "start at 0 s" in one_error_line(capsys.readouterr().err) and not out.exists()


def test_a_plan_shorter_than_its_own_phases_is_refused(plan_file, tmp_path):
    with np.load(plan_file) as z:
        keep = len(z["t"]) // 2
        short = {k: z[k][:keep] for k in ("t", "u_ff", "x_ref", "tip_ref")}
    with pytest.raises(InputError, match="time grid must end at t_pre"):
        FeedforwardPlan.load(variant(plan_file, tmp_path / "short.npz", **short))


def test_a_saved_plan_still_loads(plan_file):
    p = FeedforwardPlan.load(plan_file)
    assert p.t[0] == 0.0 and p.duration > 0.5


# ------------------------------------------------------------------ options
def test_a_target_far_outside_the_joint_ranges_is_refused_before_any_run(capsys):
    assert main(["simulate", "--controller", "pd", "--target", "1e308", "0", "--duration", "1"]) == 2
    captured = capsys.readouterr()
    assert "--target theta1" in one_error_line(captured.err) and captured.out == ""


def test_a_target_outside_the_elbow_range_is_refused(capsys):
    assert main(["simulate", "--controller", "pd", "--target", "0", "4", "--duration", "1"]) == 2
    assert "--target theta2 must lie within the joint range" in one_error_line(capsys.readouterr().err)
    assert main(["design", "lqr", "--target", "0", "4"]) == 2
    assert "--target theta2" in one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize("spec", ["exact:", "explicit:", "fem: "])
def test_a_plant_with_an_empty_count_is_refused(capsys, spec):
    assert main(["simulate", "--duration", "0.1", "--plant", spec]) == 2
    assert "--plant must give a count after the colon" in one_error_line(capsys.readouterr().err)


def test_a_long_unknown_key_is_shortened_in_the_error(tmp_path, capsys):
    assert main(["params"]) == 0
    f = tmp_path / "longkey.toml"
    f.write_text(capsys.readouterr().out + "x" * 400 + " = 1\n")
    assert main(["modes", "--params", str(f)]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "is not a known key" in line and "x" * 61 not in line


def test_every_error_line_fits_the_limit_with_its_prefix():
    assert len(error_line("y" * 5000)) == MAX_MESSAGE


# ------------------------------------------------------------------ found in round 3, fixed since
@pytest.mark.parametrize("args, expected", [
    (["plan", "--from", "0.5", "0.5", "--to", "0.1", "0.6", "--duration", "1.0", "--min-time", "--fastest"],
     "--min-time and --fastest: choose one"),
    (["simulate", "--plant", "exact:³", "--controller", "lqr", "--target", "0.1", "0.1", "--duration", "0.1"],
     "error: plant needs N between 1 and 8 modes per link"),
    (["linearize", "--theta", "0", "0", "--dt", "1e300"], "error: dt gives a non-finite sampled model"),
    (["design", "lqr", "--rate", "1e-9"], "error: rate must give a sample period of at most 1000 s"),
])
def test_refused_with_the_field_named(args, expected, capsys):
    assert main(args) == 2
    line = one_error_line(capsys.readouterr().err)
    assert line.startswith(expected) or expected in line, line


def test_a_rate_that_aliases_the_modes_is_designed_with_a_warning():
    from flexcontrol.errors import FlexcontrolWarning

    with pytest.warns(FlexcontrolWarning, match="rate 10 Hz is below twice the design model's highest natural"):
        assert main(["design", "lqr", "--rate", "10"]) == 0


def test_closed_standard_output_is_an_error_not_lost_output(tmp_path):
    """``flexcontrol modes >&-``: Python drops every print to a closed descriptor; the CLI says so."""
    r = subprocess.run(EXE + ["modes"], stdout=None, stderr=subprocess.PIPE, text=True, cwd=tmp_path, timeout=60,
                       pass_fds=(), close_fds=True, preexec_fn=lambda: os.close(1))
    assert r.returncode == 2
    assert one_error_line(r.stderr).startswith("error: standard output is closed")


def test_a_torque_profile_from_a_pipe_is_refused_in_the_library_too(tmp_path):
    """Not only the command line: TorqueProfile.parse refuses a named pipe without opening it (opening
    one blocks until a writer comes)."""
    from flexcontrol.sim.profiles import TorqueProfile

    fifo = tmp_path / "u.csv"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="must be a regular file, not a named pipe"):
        TorqueProfile.parse(f"csv:{fifo}")


def test_an_empty_torque_file_is_one_error_line_without_a_warning_first(tmp_path, capsys):
    (tmp_path / "empty.csv").write_text("# t,u1,u2\n")
    assert main(["simulate", "--torque", f"csv:{tmp_path / 'empty.csv'}", "--duration", "0.1"]) == 2
    assert "no data rows" in one_error_line(capsys.readouterr().err)


def _npz_with_headers(path, members):
    """An .npz whose members carry the given ``{name: (shape, data bytes)}``: the header declares the
    shape, the data may be short (an archive that would unpack to far more than it holds)."""
    import io
    import zipfile

    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, (shape, data) in members.items():
            buf = io.BytesIO()
            np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
            zf.writestr(f"{name}.npy", buf.getvalue() + data)
    return path


def test_a_plan_that_would_unpack_to_gigabytes_is_refused_from_its_headers(tmp_path, capsys):
    """The shape check runs on the .npy headers before any array is decompressed: the archive's
    x_ref declares 30 million rows (1.9 GB) against a 1000-sample time grid."""
    n = 1000
    members = {"t": ((n,), np.arange(n, dtype="<f8").tobytes()), "u_ff": ((n, 2), bytes(16 * n)),
               "x_ref": ((30_000_000, 8), b""), "tip_ref": ((n, 2), bytes(16 * n))}
    p = _npz_with_headers(tmp_path / "bomb.npz", members)
    assert main(["simulate", "--plan", str(p), "--controller", "none"]) == 2
    assert "array x_ref must have shape (1000, 8) (got 'shape (30000000, 8)')" in one_error_line(capsys.readouterr().err)


def test_a_trajectory_that_would_unpack_beyond_the_memory_budget_is_refused_from_its_headers(tmp_path):
    from flexcontrol.sim.trajectory import Trajectory

    n = 200_000_000      # consistent shapes, 4.8 GB declared: above the default 2 GiB budget
    members = {k: (shape, b"") for k, shape in (("t", (n,)), ("q", (n, 6)), ("qd", (n, 6)), ("u", (n, 2)),
                                                   ("tip", (n, 2)), ("energy", (n,)))}
    p = _npz_with_headers(tmp_path / "bomb.npz", members)
    with pytest.raises(InputError, match="would unpack to .* GiB, above the memory limit"):
        Trajectory.load(p)
