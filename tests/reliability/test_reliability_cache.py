"""A corrupted compiled-library cache never crashes a run: the next run finds the damage by the
library's SHA-256 and its own key (not by loading it), rebuilds it with one warning line and
simulates."""

import hashlib
import json
import os
import shutil
import subprocess
import sys
import warnings

import pytest
from conftest import locked, session_folder

from flexcontrol.model import native

CMD = [sys.executable, "-m", "flexcontrol.cli.app", "simulate", "--duration", "0.1"]


def _env(cache):
    env = dict(os.environ, FLEXCONTROL_CACHE=str(cache), MPLBACKEND="Agg", FLEXCONTROL_HEARTBEAT="0")
    env.pop("FLEXCONTROL_NO_COMPILE", None)
    return env


def _run(cache):
    return subprocess.run(CMD, env=_env(cache), capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def first_runs(tmp_path_factory):
    """Three open-loop runs started at once on one empty cache: ``(cache, [(status, stderr), ...])``.
    Run once per test session (under pytest-xdist, by the first worker to ask, under a file lock;
    the others read its record); the cache they leave is the seed of the damage tests below, which
    work on copies of it."""
    shared = session_folder(tmp_path_factory, "reliability-cache")
    shared.mkdir(exist_ok=True)
    cache, record = shared / "cache", shared / "runs.json"
    with locked(shared / "lock"):
        if not record.exists():
            shutil.rmtree(cache, ignore_errors=True)  # a run that raised part-way
            procs = [subprocess.Popen(CMD, env=_env(cache), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                     for _ in range(3)]
            runs = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
            for p in procs:
                p.stdout.close()
                p.stderr.close()
            record.write_text(json.dumps(runs))
    return cache, [tuple(r) for r in json.loads(record.read_text())]


@pytest.fixture(scope="module")
def seeded(first_runs):
    """A cache holding the model and driver libraries of one open-loop run."""
    cache, runs = first_runs
    if not list(cache.glob("fc_model_*.so")):
        pytest.skip("no C compiler")
    assert [rc for rc, _ in runs] == [0, 0, 0], runs
    return cache


def _flip(p):
    data = bytearray(p.read_bytes())
    for i in (100, len(data) // 2):
        data[i] ^= 0xFF
    p.write_bytes(bytes(data))


def _as_folder(p):
    p.unlink()
    p.mkdir()
    (p / "x").write_text("x")


DAMAGE = {
    "truncated": lambda p: p.write_bytes(p.read_bytes()[:1000]),
    "flipped": _flip,
    "empty": lambda p: p.write_bytes(b""),
    "text": lambda p: p.write_text("not a library\n"),
    "folder": _as_folder,
    "hash-missing": lambda p: p.with_suffix(".sha256").unlink(),
    "hash-folder": lambda p: _as_folder(p.with_suffix(".sha256")),
    "hash-wrong": lambda p: p.with_suffix(".sha256").write_text("0" * 64 + "\n"),
}


#: the reason each kind of damage is reported with
REASON = {"truncated": "its bytes do not match their SHA-256", "flipped": "its bytes do not match their SHA-256",
          "empty": "its bytes do not match their SHA-256", "text": "its bytes do not match their SHA-256",
          "folder": "it is not a regular file", "hash-missing": "its hash file is missing",
          "hash-folder": "its hash file is missing", "hash-wrong": "its bytes do not match their SHA-256"}

#: Every kind is checked on a small library in this process (test_each_kind_of_damage_is_found_and_
#: rebuilt_once: the load_library call through which the model's and the driver's libraries are
#: loaded, its integrity check and rebuild, on a compilation of milliseconds). Here, in the command
#: itself (two runs, one compiling a real library, ~2 s each): damaged bytes of the model's library
#: (both libraries rebuilt in one command: test_swapped_libraries_are_both_rebuilt_with_one_warning);
#: every other kind on the model's library and two on the driver's with -m slow.
QUICK = {("fc_model", "truncated")}
CASES = [pytest.param(lib, k, marks=() if (lib, k) in QUICK else pytest.mark.slow)
         for lib, k in [("fc_model", k) for k in sorted(DAMAGE)] + [("fc_driver", "truncated"), ("fc_driver", "flipped")]]


@pytest.mark.parametrize("library,kind", CASES)
def test_damaged_library_is_rebuilt_with_one_warning(seeded, tmp_path, library, kind):
    cache = tmp_path / "cache"
    shutil.copytree(seeded, cache)
    (lib,) = cache.glob(f"{library}_*.so")
    original = (seeded / lib.name).read_bytes()
    DAMAGE[kind](lib)
    r = _run(cache)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    assert lines == [f"warning: cached library {lib.name} failed its integrity check ({REASON[kind]}); "
                     "rebuilding it", "success: reached t = 0.1 s"], r.stderr
    # rebuilt from the same source: the same bytes, with its hash beside it
    assert lib.is_file() and lib.read_bytes() == original
    assert lib.with_suffix(".sha256").read_text().strip() == hashlib.sha256(original).hexdigest()
    # and the run after that is clean
    again = _run(cache)
    assert again.returncode == 0 and again.stderr.strip() == "success: reached t = 0.1 s", again.stderr


PROBE = "int fc_probe(void) { return 7; }\n"


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    """A small library (one function) built into a cache of its own."""
    if native.compiler_available() is None:
        pytest.skip("no C compiler")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("FLEXCONTROL_CACHE", str(tmp_path_factory.mktemp("probe")))
        return native.build_library("fc_probe", PROBE)


@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_each_kind_of_damage_is_found_and_rebuilt_once(probe, tmp_path, monkeypatch, kind):
    cache = tmp_path / "cache"
    shutil.copytree(probe.parent, cache)
    monkeypatch.setenv("FLEXCONTROL_CACHE", str(cache))
    monkeypatch.setattr(native, "_REPAIRED", [])  # a command of its own: its first repair is warned about
    lib, original = cache / probe.name, probe.read_bytes()
    DAMAGE[kind](lib)
    with pytest.warns(RuntimeWarning) as rec:
        handle = native.load_library("fc_probe", PROBE, ("fc_probe",))
    assert [str(w.message) for w in rec] == [f"cached library {lib.name} failed its integrity check "
                                             f"({REASON[kind]}); rebuilding it"]
    assert handle.fc_probe() == 7
    # rebuilt from the same source: the same bytes, with its hash beside it; then reused silently
    assert lib.is_file() and lib.read_bytes() == original
    assert lib.with_suffix(".sha256").read_text().strip() == hashlib.sha256(original).hexdigest()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert native.build_library("fc_probe", PROBE) == lib


def test_concurrent_first_runs_share_one_cache(first_runs):
    # three processes compile the same libraries into an empty cache at once: each publishes
    # atomically, so every run loads a complete library and the cache ends consistent
    cache, results = first_runs
    assert [rc for rc, _ in results] == [0, 0, 0], results
    assert all(err.strip() == "success: reached t = 0.1 s" for _, err in results), results
    libs = sorted(cache.glob("*.so"))
    assert [p.name.split("_")[1] for p in libs] == ["driver", "model"]
    for lib in libs:
        assert lib.with_suffix(".sha256").read_text().strip() == hashlib.sha256(lib.read_bytes()).hexdigest()
    assert not [p for p in cache.iterdir() if p.suffix == ".tmp"]


def test_swapped_libraries_are_both_rebuilt_with_one_warning(seeded, tmp_path):
    # the model's and the driver's libraries exchanged, each with its own (matching) hash file:
    # the hashes agree, the keys in the bytes do not; both are rebuilt, the command warns once
    cache = tmp_path / "cache"
    shutil.copytree(seeded, cache)
    (model,) = cache.glob("fc_model_*.so")
    (driver,) = cache.glob("fc_driver_*.so")
    originals = {p: p.read_bytes() for p in (model, driver)}
    for a, b in ((model, driver), (model.with_suffix(".sha256"), driver.with_suffix(".sha256"))):
        tmp = a.with_name("swap")
        a.rename(tmp)
        b.rename(a)
        tmp.rename(b)
    r = _run(cache)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 2 and "it was built from another source" in lines[0], r.stderr
    assert lines[1] == "success: reached t = 0.1 s"
    assert all(p.read_bytes() == data for p, data in originals.items())


def test_pruning_ignores_libraries_removed_meanwhile(tmp_path, monkeypatch):
    """Another process may delete cache entries between the listing and their dates: the pruning
    skips them instead of failing the build that triggered it."""
    from pathlib import Path

    from flexcontrol.model import native

    for i in range(4):
        (tmp_path / f"lib{i}_k{i}.so").write_bytes(b"x")
    real = Path.stat

    def flaky(self, *a, **k):
        if self.name == "lib1_k1.so":
            raise FileNotFoundError(self)
        return real(self, *a, **k)

    monkeypatch.setattr(Path, "stat", flaky)
    monkeypatch.setattr(native, "MAX_CACHED", 2)
    native._prune(tmp_path)
    monkeypatch.setattr(Path, "stat", real)
    assert len(list(tmp_path.glob("*.so"))) == 3      # lib1 (undatable) kept, one of the other three pruned
