"""The Dask executor of flexcontrol.studies.framework.run_cases on a local cluster (loopback only)."""

import json

import pytest

distributed = pytest.importorskip("distributed")

from flexcontrol.studies.framework import run_cases  # noqa: E402
from flexcontrol.studies.builtin import robustness as rb  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as c:
        yield c


@pytest.fixture(scope="module")
def cases(arm):
    """A small robustness sweep: short runs of cheap controllers on two plants."""
    out = [dict(c, duration=0.3, draws=1) for c in rb.make_cases(arm, quick=True) if c["controller"] in ("pd", "dlqr")]
    assert len(out) == 2 * rb.PLANTS["linear"][0]
    return out


@pytest.fixture(scope="module")
def local_results(cases, tmp_path_factory):
    return run_cases(cases, rb.evaluate_case, out_dir=tmp_path_factory.mktemp("local"), executor="local")


def test_dask_equals_local_and_resumes(cluster, cases, local_results, tmp_path):
    out = tmp_path / "cases"
    got = run_cases(cases, rb.evaluate_case, out_dir=out, executor="dask", scheduler=cluster.scheduler_address)
    assert got == local_results  # same numbers, whichever process computed them
    assert all(run["status"] == "success" for r in got for run in r["runs"])  # short runs: all reach their end time
    files = sorted(out.glob("*.json"))
    assert len(files) == len(cases)
    for f in files:
        doc = json.loads(f.read_text())
        assert doc["case"] in cases and doc["fn"].endswith("robustness:evaluate_case")

    # resume: remove one case; only that one is computed again, the others are not touched
    stamps = {f.name: f.stat().st_mtime_ns for f in files}
    files[2].unlink()
    again = run_cases(cases, rb.evaluate_case, out_dir=out, executor="dask", scheduler=cluster.scheduler_address)
    assert again == local_results
    for f in sorted(out.glob("*.json")):
        if f.name != files[2].name:
            assert f.stat().st_mtime_ns == stamps[f.name]
    assert files[2].is_file()

    # a complete sweep needs no cluster at all: nothing listens on this address
    done = run_cases(cases, rb.evaluate_case, out_dir=out, executor="dask", scheduler="tcp://127.0.0.1:9")
    assert done == local_results


def test_dask_error_in_a_case_propagates(cluster, tmp_path):
    with pytest.raises(KeyError):
        run_cases([{"x": 1}, {"y": 2}], _needs_x, out_dir=tmp_path, executor="dask",
                  scheduler=cluster.scheduler_address)


def _needs_x(case):
    return case["x"]


USER_STUDY = '''"""A user's study file: its case function lives in a module the workers only know by its path."""
from flexcontrol.studies.framework import StudyResult, run_cases

NAME = "user-squares"
TITLE = "Squares"


def square(case):
    return {"x": case["x"], "y": case["x"] ** 2}


def run(arm, out_dir, *, quick, progress):
    rows = run_cases([{"x": k} for k in range(4)], square, out_dir=out_dir / "cases", progress=progress)
    return StudyResult(name=NAME, title=TITLE, message="4 squares", summary="Squares of 0 to 3.",
                       metrics={"sum": sum(r["y"] for r in rows)})
'''


@pytest.mark.parametrize("executor", ["local", "dask"])
def test_a_study_file_run_by_its_path_runs_on_the_pool_and_on_dask(arm, cluster, tmp_path, executor):
    from flexcontrol.studies.framework import run_study

    path = tmp_path / "squares.py"
    path.write_text(USER_STUDY)
    kwargs = {"scheduler": cluster.scheduler_address} if executor == "dask" else {}
    got = run_study(str(path), arm, tmp_path / executor, executor=executor, **kwargs)
    ref = run_study(str(path), arm, tmp_path / "serial", executor="serial")
    assert got.metrics == ref.metrics == {"sum": 14}


def test_a_study_file_that_is_gone_does_not_stop_another_sweep(arm, cluster, tmp_path):
    # a study file loaded earlier in the process and deleted since: sweeps of other case
    # functions (here the built-in robustness study's) send their workers nothing of it
    from flexcontrol.studies.framework import run_study

    path = tmp_path / "gone.py"
    path.write_text(USER_STUDY.replace('NAME = "user-squares"', 'NAME = "user-gone"'))
    run_study(str(path), arm, tmp_path / "first", executor="serial")
    path.unlink()
    cases = [dict(c, duration=0.1, draws=1) for c in rb.make_cases(arm, quick=True) if c["controller"] == "pd"][:2]
    got = run_cases(cases, rb.evaluate_case, out_dir=tmp_path / "dask", executor="dask",
                    scheduler=cluster.scheduler_address)
    assert got == run_cases(cases, rb.evaluate_case, out_dir=tmp_path / "serial", executor="serial")
