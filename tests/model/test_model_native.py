"""The compile-and-load path: cache key, integrity check, bound, time-out, one build per library."""

import ctypes
import threading
import time
import warnings

import pytest

from flexcontrol.errors import CompileError
from flexcontrol.model import native

SRC = "int fc_answer(void) { return %d; }\n"

pytestmark = pytest.mark.skipif(native.compiler_available() is None, reason="needs a C compiler")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FLEXCONTROL_CACHE", str(tmp_path))
    monkeypatch.setattr(native, "_REPAIRED", [])  # each test is a command of its own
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
    with pytest.warns(RuntimeWarning, match=r"integrity check \(its bytes do not match their SHA-256\)") as rec:
        again = native.build_library("t", SRC % 7)
    assert len(rec) == 1 and again == lib
    assert lib.with_suffix(".sha256").read_text().strip() == native._file_hash(lib)


def test_cache_is_bounded(cache, monkeypatch):
    monkeypatch.setattr(native, "MAX_CACHED", 2)
    for k in range(3):
        native.build_library(f"t{k}", SRC % k)
    assert len(list(cache.glob("*.so"))) == 2 and len(list(cache.glob("*.sha256"))) == 2


def test_a_compilation_past_the_set_time_limit_is_an_error_not_a_fallback(cache, monkeypatch):
    monkeypatch.setenv(native.ENV_COMPILE_TIMEOUT, "1e-6")
    with pytest.raises(CompileError, match="exceeded FLEXCONTROL_COMPILE_TIMEOUT=1e-06 s"):
        native.build_library("t", SRC % 3)
    assert not list(cache.glob("*.so"))


def test_without_a_limit_a_slow_build_is_waited_for_and_logged(cache, monkeypatch, caplog):
    # a compiler that takes 0.3 s, polled every 0.1 s: the build completes, with progress lines
    monkeypatch.setattr(native, "PROGRESS_S", 0.1)
    real = native._run_compiler

    def slow(cmd, name="the library"):
        return real(["sh", "-c", 'sleep 0.3; exec "$0" "$@"', *cmd], name)
    monkeypatch.setattr(native, "_run_compiler", slow)
    with caplog.at_level("INFO", logger="flexcontrol.compile"):
        lib = native.build_library("t", SRC % 4)
    assert ctypes.CDLL(str(lib)).fc_answer() == 4
    assert any("still compiling t" in r.getMessage() for r in caplog.records)


def test_a_compiler_error_is_a_compile_error_naming_the_library(cache):
    with pytest.raises(CompileError, match="C compilation of broken failed"):
        native.build_library("broken", "int f(void) { return }\n")


def test_a_bad_time_limit_is_refused_naming_the_variable(monkeypatch):
    monkeypatch.setenv(native.ENV_COMPILE_TIMEOUT, "soon")
    with pytest.raises(ValueError, match="FLEXCONTROL_COMPILE_TIMEOUT must be a number of seconds > 0"):
        native.compile_timeout()


def test_the_library_carries_its_key_in_its_bytes_and_symbol_table(cache):
    lib = native.build_library("t", SRC % 5)
    key = native._key_of(lib)
    assert (native.KEY_MARK + key).encode() in lib.read_bytes()
    handle = native.load_library("t", SRC % 5, ("fc_answer",))
    text = native.KEY_MARK + key
    assert (ctypes.c_char * (len(text) + 1)).in_dll(handle, f"fc_cache_key_{key}").value.decode() == text


def test_a_swapped_library_with_a_matching_hash_is_rebuilt_with_one_warning(cache):
    a, b = native.build_library("ta", SRC % 1), native.build_library("tb", SRC % 2)
    data_a, data_b = a.read_bytes(), b.read_bytes()
    for x, y in ((a, b), (a.with_suffix(".sha256"), b.with_suffix(".sha256"))):
        x_bytes, y_bytes = x.read_bytes(), y.read_bytes()
        x.write_bytes(y_bytes)
        y.write_bytes(x_bytes)
    with pytest.warns(RuntimeWarning, match="it was built from another source") as rec:
        assert native.load_library("ta", SRC % 1).fc_answer() == 1
        assert native.load_library("tb", SRC % 2).fc_answer() == 2
    assert len(rec) == 1  # one warning per command, however many entries it repairs
    assert a.read_bytes() == data_a and b.read_bytes() == data_b


def test_a_library_lacking_a_requested_symbol_is_rebuilt_then_refused(cache):
    with pytest.warns(RuntimeWarning, match="symbol table lacks fc_missing"):
        with pytest.raises(CompileError, match="cannot be used .its symbol table lacks fc_missing"):
            native.load_library("t", SRC % 6, ("fc_missing",))


def test_concurrent_builds_of_one_library_compile_it_once(cache, monkeypatch):
    calls = []
    real = native._compile

    def counted(*args):
        calls.append(1)
        time.sleep(0.2)  # long enough that the second build arrives while the first holds the lock
        return real(*args)
    monkeypatch.setattr(native, "_compile", counted)
    libs = []
    threads = [threading.Thread(target=lambda: libs.append(native.build_library("t", SRC % 8))) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(calls) == 1 and len(set(libs)) == 1 and ctypes.CDLL(str(libs[0])).fc_answer() == 8
