"""A corrupted compiled-library cache never crashes a run: the next run finds the damage by the
library's SHA-256 and its own key (not by loading it), rebuilds it with one warning line and
simulates."""

import hashlib
import os
import shutil
import subprocess
import sys

import pytest

CMD = [sys.executable, "-m", "flexcontrol.cli.app", "simulate", "--duration", "0.1"]


def _run(cache):
    env = dict(os.environ, FLEXCONTROL_CACHE=str(cache), MPLBACKEND="Agg", FLEXCONTROL_HEARTBEAT="0")
    env.pop("FLEXCONTROL_NO_COMPILE", None)
    return subprocess.run(CMD, env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def seeded(tmp_path_factory):
    """A cache holding the model and driver libraries of one open-loop run."""
    cache = tmp_path_factory.mktemp("cache")
    r = _run(cache)
    if not list(cache.glob("fc_model_*.so")):
        pytest.skip("no C compiler")
    assert r.returncode == 0, r.stderr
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

#: every kind on the model's library; the driver goes through the same code, two kinds suffice.
#: ~1.7 s each (two runs, one compiling): the quick set covers bytes, folders and the hash file.
QUICK = {("fc_model", "truncated"), ("fc_model", "folder"), ("fc_model", "hash-wrong"), ("fc_driver", "flipped")}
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


def test_concurrent_first_runs_share_one_cache(tmp_path):
    # three processes compile the same libraries into an empty cache at once: each publishes
    # atomically, so every run loads a complete library and the cache ends consistent
    cache = tmp_path / "cache"
    env = dict(os.environ, FLEXCONTROL_CACHE=str(cache), MPLBACKEND="Agg", FLEXCONTROL_HEARTBEAT="0")
    env.pop("FLEXCONTROL_NO_COMPILE", None)
    procs = [subprocess.Popen(CMD, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(3)]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    for p in procs:
        p.stdout.close()
        p.stderr.close()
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
