"""The one compile-and-load path: C source -> cached shared library -> ctypes / CasADi.

:func:`build_library` compiles a C source with the system compiler (``$CC``, default ``cc``)
into a shared library in the cache directory (``$FLEXCONTROL_CACHE`` or
``~/.cache/flexcontrol``), at an optimisation level chosen from the source's size
(:func:`optimisation_for`: generated model code is long straight-line arithmetic, on which
``-O3`` costs minutes and gains nothing over ``-O1``). Policies, written once here and used by every compiled part of the
package (model functions, the simulator's driver, planners' steps):

* **key**: the SHA-256 of source, flags and compiler path: a changed model builds a new library,
  an unchanged one is reused across runs;
* **waiting, not swapping**: a compilation takes as long as it takes (on a loaded machine a large
  model can take minutes); every :data:`PROGRESS_S` it logs that it is still compiling. A limit
  can be set with ``$FLEXCONTROL_COMPILE_TIMEOUT`` (seconds; :data:`COMPILE_TIMEOUT_S` by
  default, None: no limit); a compilation that fails or exceeds it raises
  :class:`~flexcontrol.errors.CompileError`: a run never continues silently on a different,
  much slower path. The compiler runs in its own process group, which a time-out or an
  interruption ends whole (no compiler process outlives its build);
* **one build per library across processes**: a build holds an exclusive lock on the library's
  ``.lock`` file, so processes that need the same library at once (parallel tests, a study's
  workers) wait for one compilation instead of each running their own;
* **integrity**: a library is published atomically (staged, then renamed) together with the
  SHA-256 of its bytes, and carries its own cache key as an exported symbol
  (``fc_cache_key_<key>``, whose text is also in its bytes). Before loading, the file's hash is
  checked against the sidecar and its bytes for its key; after loading, its symbol table for
  the key and the caller's symbols. Any mismatch (a truncated, altered, swapped or foreign
  library) deletes the entry and rebuilds it; the first such repair in a process prints one
  warning line, later ones are logged;
* **bound**: at most :data:`MAX_CACHED` libraries are kept; publishing a new one removes the
  least recently used beyond the bound.

Where no C compiler is available (or ``FLEXCONTROL_NO_COMPILE=1``) callers get ``None`` and use
CasADi's virtual machine: identical results to round-off, slower; the first such call in a
process logs a warning saying so.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from pathlib import Path

__all__ = ["cache_dir", "compiler_available", "build_library", "load_library", "casadi_source",
           "compile_function", "COMPILE_TIMEOUT_S", "MAX_CACHED", "PROGRESS_S", "ENV_COMPILE_TIMEOUT"]

#: Logger of the compilations (INFO: what is compiled, its size and level, and how long it took;
#: the study commands print it).
LOGGER = logging.getLogger("flexcontrol.compile")
#: Time allowed for one compilation, s (None: no limit; a build is waited for).
COMPILE_TIMEOUT_S: float | None = None
#: Environment variable setting the time allowed for one compilation, s.
ENV_COMPILE_TIMEOUT = "FLEXCONTROL_COMPILE_TIMEOUT"
#: Interval of the "still compiling" log lines, s.
PROGRESS_S = 30.0
#: Text before the cache key in every library (an exported string ``fc_cache_key_<key>``).
KEY_MARK = "flexcontrol-cache-key:"
#: Largest number of libraries kept in the cache directory.
MAX_CACHED = 400

_LOADED: dict[str, object] = {}
_REPAIRED: list[str] = []   # libraries repaired in this process (the first one is warned about)
_NO_COMPILER_LOGGED: list[bool] = []


def cache_dir() -> Path:
    """Directory of compiled libraries."""
    root = os.environ.get("FLEXCONTROL_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "flexcontrol"


def compiler_available() -> str | None:
    """Path of the C compiler used, or None."""
    if os.environ.get("FLEXCONTROL_NO_COMPILE") == "1":
        return None
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def _no_compiler() -> None:
    if not _NO_COMPILER_LOGGED:
        _NO_COMPILER_LOGGED.append(True)
        LOGGER.warning("no C compiler (or FLEXCONTROL_NO_COMPILE=1): models run on CasADi's virtual machine, "
                       "with the same results and slower")


def compile_timeout() -> float | None:
    """The time allowed for one compilation, s: ``$FLEXCONTROL_COMPILE_TIMEOUT``, else
    :data:`COMPILE_TIMEOUT_S` (None: no limit)."""
    text = os.environ.get(ENV_COMPILE_TIMEOUT)
    if text is None or not text.strip():
        return COMPILE_TIMEOUT_S
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value > 0 and value != float("inf")):
        from flexcontrol.errors import InputError

        raise InputError(ENV_COMPILE_TIMEOUT, text, "must be a number of seconds > 0")
    return value


def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _mtime(p: Path) -> float | None:
    try:
        return p.stat().st_mtime
    except OSError:      # removed meanwhile by another process's pruning
        return None


def _prune(out: Path) -> None:
    dated = [(t, p) for p in out.glob("*.so") if (t := _mtime(p)) is not None]
    libs = [p for _, p in sorted(dated)]
    for old in libs[: max(0, len(libs) - MAX_CACHED)]:
        for p in (old, old.with_suffix(".sha256"), old.with_suffix(".lock")):
            try:
                p.unlink()
            except OSError:
                pass


def _key_of(lib: Path) -> str:
    return lib.stem.rsplit("_", 1)[-1]


def _stamp(key: str) -> str:
    """C text that puts ``key`` into the library: in its bytes and as an exported symbol."""
    return f'\nconst char fc_cache_key_{key}[] = "{KEY_MARK}{key}";\n'


def _defect(lib: Path) -> str | None:
    """Why the cache entry ``lib`` cannot be used (None: it can): not a regular file, no hash
    file, bytes that do not match their SHA-256, or bytes without the entry's own key."""
    if lib.is_symlink() or not lib.is_file():
        return "it is not a regular file"
    sig = lib.with_suffix(".sha256")
    try:
        data = lib.read_bytes()
        if not sig.is_file():
            return "its hash file is missing"
        if sig.read_text().strip() != hashlib.sha256(data).hexdigest():
            return "its bytes do not match their SHA-256"
    except (OSError, UnicodeDecodeError):
        return "it cannot be read"
    if (KEY_MARK + _key_of(lib)).encode() not in data:
        return "it was built from another source"
    return None


def _repair(lib: Path, reason: str) -> None:
    """Remove a damaged entry; warn about the first repair of the process, log the others."""
    if not _REPAIRED:
        warnings.warn(f"cached library {lib.name} failed its integrity check ({reason}); rebuilding it",
                      RuntimeWarning, stacklevel=4)
    else:
        LOGGER.info("cached library %s failed its integrity check (%s); rebuilding it", lib.name, reason)
    _REPAIRED.append(lib.name)
    _remove(lib)
    _remove(lib.with_suffix(".sha256"))


@contextlib.contextmanager
def _locked(lib: Path, name: str):
    """Hold an exclusive lock on ``lib``'s ``.lock`` file (POSIX; elsewhere no lock)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    lib.parent.mkdir(parents=True, exist_ok=True)
    with open(lib.with_suffix(".lock"), "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            started = time.perf_counter()
            LOGGER.info("waiting for another process compiling %s", name)
            fcntl.flock(fh, fcntl.LOCK_EX)
            LOGGER.info("waited %.1f s for %s", time.perf_counter() - started, name)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _remove(path: Path) -> None:
    """Remove a cache entry, whatever it has become (file, link or folder)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def _compile(cc: str, src: str, lib: Path, opt: str, name: str) -> None:
    out = lib.parent
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        c_file = Path(tmp, "src.c")
        c_file.write_text(src)
        tmp_lib = Path(tmp, "lib.so")
        _run_compiler([cc, opt, "-shared", "-fPIC", "-o", str(tmp_lib), str(c_file), "-lm"], name)
        digest = _file_hash(tmp_lib)
        fd, staged = tempfile.mkstemp(dir=out, suffix=".so.tmp")
        os.close(fd)
        shutil.copyfile(tmp_lib, staged)
        fd, staged_sig = tempfile.mkstemp(dir=out, suffix=".sha.tmp")
        os.close(fd)
        Path(staged_sig).write_text(digest + "\n")
        _remove(lib.with_suffix(".sha256"))
        os.replace(staged_sig, lib.with_suffix(".sha256"))
        os.replace(staged, lib)
    _prune(out)


def _run_compiler(cmd, name: str = "the library") -> None:
    """Run the compiler in a process group of its own, logging every :data:`PROGRESS_S` that it
    is still running; past :func:`compile_timeout`, or on an interruption, end the whole group
    (the driver's ``cc1`` children too) before raising."""
    import signal

    from flexcontrol.errors import CompileError

    limit = compile_timeout()
    started = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        while True:
            elapsed = time.perf_counter() - started
            wait = PROGRESS_S if limit is None else max(0.0, min(PROGRESS_S, limit - elapsed))
            try:
                out, err = proc.communicate(timeout=wait)
                break
            except subprocess.TimeoutExpired:
                elapsed = time.perf_counter() - started
                if limit is not None and elapsed >= limit:
                    raise CompileError(f"compilation of {name} exceeded {ENV_COMPILE_TIMEOUT}={limit:g} s "
                                       "(raise it, or unset it to wait for the build)") from None
                LOGGER.info("still compiling %s (%.0f s)", name, elapsed)
    except BaseException:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except OSError:
            pass
        proc.wait()
        raise
    if proc.returncode != 0:
        first = next((ln for ln in err.decode(errors="replace").splitlines() if "error" in ln),
                     err.decode(errors="replace").strip()[:200])
        raise CompileError(f"C compilation of {name} failed ({first[:200]}; compiler {cmd[0]})")


#: Source sizes (bytes) up to which ``-O3`` and ``-O1`` are used; larger sources get ``-O0``.
#: Measured on the exact model with three modes per link (0.6 MB of generated C): ``-O3`` 25 s,
#: ``-O1`` 8 s, ``-O0`` 2 s to compile; evaluation 8.5, 6.8 and 19.6 us.
OPT_LEVELS = ((100_000, "-O3"), (1_000_000, "-O1"))


def optimisation_for(source: str) -> str:
    """The optimisation flag for a C source of this size (see :data:`OPT_LEVELS`).

    Examples
    --------
    >>> optimisation_for("x" * 10), optimisation_for("x" * 500_000), optimisation_for("x" * 2_000_000)
    ('-O3', '-O1', '-O0')
    """
    for size, flag in OPT_LEVELS:
        if len(source) <= size:
            return flag
    return "-O0"


def build_library(name: str, source: str, *, opt: str | None = None) -> Path | None:
    """Compile ``source`` into the cache (or reuse it) and return the library's path.

    Parameters
    ----------
    name : str
        Library name prefix (the cache key is added to it).
    source : str
        C source of one translation unit.
    opt : str, optional
        Optimisation flag (default: :func:`optimisation_for` the source).

    Returns
    -------
    pathlib.Path or None
        The checked library in the cache; None without a C compiler.

    Raises
    ------
    flexcontrol.errors.CompileError
        The compiler failed, exceeded ``$FLEXCONTROL_COMPILE_TIMEOUT``, or the cache cannot be
        written.
    """
    from flexcontrol.errors import CompileError

    cc = compiler_available()
    if cc is None:
        _no_compiler()
        return None
    opt = optimisation_for(source) if opt is None else opt
    key = hashlib.sha256((source + opt + cc).encode()).hexdigest()[:24]
    lib = cache_dir() / f"{name}_{key}.so"
    try:
        with _locked(lib, name):
            if lib.exists() or lib.is_symlink():
                reason = _defect(lib)
                if reason is not None:
                    _repair(lib, reason)
            if not lib.exists():
                started = time.perf_counter()
                LOGGER.info("compiling %s (%d kB of C, %s)", name, len(source) // 1024, opt)
                _compile(cc, source + _stamp(key), lib, opt, name)
                LOGGER.info("compiled %s in %.1f s", name, time.perf_counter() - started)
            else:
                os.utime(lib)
    except OSError as err:
        raise CompileError(f"C compilation of {name} failed: the cache {str(cache_dir())!r} cannot be written "
                           f"({err.strerror or err}; set FLEXCONTROL_CACHE to a writable folder)") from None
    return lib


def _checked_load(name: str, source: str, open_lib, symbols=(), opt: str | None = None):
    """Build ``source``, open it with ``open_lib(path)`` and check its symbol table (its own key
    and ``symbols``); a library that fails to open or lacks a symbol is rebuilt once."""
    from flexcontrol.errors import CompileError

    for attempt in (0, 1):
        lib = build_library(name, source, opt=opt)
        if lib is None:
            return None
        key = str(lib)
        if key in _LOADED:
            return _LOADED[key]
        try:
            handle = ctypes.CDLL(key)
            missing = [s for s in (f"fc_cache_key_{_key_of(lib)}", *symbols) if not hasattr(handle, s)]
            reason = f"its symbol table lacks {', '.join(missing)}" if missing else None
        except OSError as err:
            reason = f"it cannot be loaded: {str(err).splitlines()[0][:120]}"
        if reason is None:
            _LOADED[key] = open_lib(key)
            return _LOADED[key]
        if attempt:
            raise CompileError(f"library {lib.name} built from {name}'s source cannot be used ({reason})")
        _repair(lib, reason)
    return None  # pragma: no cover


def load_library(name: str, source: str, symbols=(), *, opt: str | None = None):
    """:func:`build_library`, then ``ctypes.CDLL`` (one load per library and process), or None
    without a compiler; the loaded library's symbols (its key, and ``symbols``) are checked."""
    return _checked_load(name, source, ctypes.CDLL, symbols, opt)


def casadi_source(*functions) -> str:
    """C source of CasADi functions (one translation unit, no header, no main)."""
    import casadi as ca

    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("fc_gen.c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)
        return Path(tmp, "fc_gen.c").read_text()


def compile_function(fn, *, opt: str | None = None):
    """A compiled equivalent of CasADi function ``fn`` (or ``fn`` itself as fallback).

    Parameters
    ----------
    fn : casadi.Function
        Function to compile (SX-based for best results).
    opt : str
        Optimisation flag passed to the compiler.

    Returns
    -------
    casadi.Function
        Same name, inputs and outputs as ``fn``.
    """
    import casadi as ca

    loaded = _checked_load(fn.name(), casadi_source(fn), lambda path: ca.external(fn.name(), path),
                           (fn.name(),), opt)
    return fn if loaded is None else loaded
