"""The compile-and-load path: cache key, integrity check, bound, time-out."""

import ctypes
import warnings

import pytest

from flexcontrol.model import native

SRC = "int fc_answer(void) { return %d; }\n"

pytestmark = pytest.mark.skipif(native.compiler_available() is None, reason="needs a C compiler")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLEXCONTROL_CACHE", str(tmp_path))
    return tmp_path


def test_library_is_published_with_its_hash_and_reused(cache):
    lib = native.build_library("t", SRC % 42)
    assert lib.exists() and lib.with_suffix(".sha256").read_text().strip() == native._file_hash(lib)
    assert ctypes.CDLL(str(lib)).fc_answer() == 42
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert native.build_library("t", SRC % 42) == lib  # reused, silently


def test_altered_library_is_deleted_and_rebuilt_with_one_warning(cache):
    lib = native.build_library("t", SRC % 7)
    with open(lib, "ab") as fh:
        fh.write(b"garbage")
    with pytest.warns(RuntimeWarning, match="integrity check") as rec:
        again = native.build_library("t", SRC % 7)
    assert len(rec) == 1 and again == lib
    assert lib.with_suffix(".sha256").read_text().strip() == native._file_hash(lib)


def test_cache_is_bounded(cache, monkeypatch):
    monkeypatch.setattr(native, "MAX_CACHED", 2)
    for k in range(3):
        native.build_library(f"t{k}", SRC % k)
    assert len(list(cache.glob("*.so"))) == 2 and len(list(cache.glob("*.sha256"))) == 2


def test_compile_time_out_falls_back_with_a_warning(cache, monkeypatch):
    monkeypatch.setattr(native, "COMPILE_TIMEOUT_S", 1e-6)
    with pytest.warns(RuntimeWarning, match="C compilation of t failed"):
        assert native.build_library("t", SRC % 3) is None
