"""The one compile-and-load path: C source -> cached shared library -> ctypes / CasADi.

:func:`build_library` compiles a C source with the system compiler (``$CC``, default ``cc``)
into a shared library in the cache directory (``$FLEXCONTROL_CACHE`` or
``~/.cache/flexcontrol``), at an optimisation level chosen from the source's size
(:func:`optimisation_for`: generated model code is long straight-line arithmetic, on which
``-O3`` costs minutes and gains nothing over ``-O1``). Policies, written once here and used by every compiled part of the
package (model functions, the simulator's driver, planners' steps):

* **key**: the SHA-256 of source, flags and compiler path: a changed model builds a new library,
  an unchanged one is reused across runs;
* **time-out**: :data:`COMPILE_TIMEOUT_S` per compilation; a failure or time-out warns once and
  the caller falls back to CasADi's virtual machine (or Python); the compiler runs in its own
  process group, which a time-out ends whole (no compiler process outlives its build);
* **integrity**: a library is published atomically (staged, then renamed) together with the
  SHA-256 of its bytes; before loading, the file's hash is checked against it, and a mismatch
  (truncated or altered file) deletes the library and rebuilds it with one warning line;
* **bound**: at most :data:`MAX_CACHED` libraries are kept; publishing a new one removes the
  least recently used beyond the bound.

Where no C compiler is available (or ``FLEXCONTROL_NO_COMPILE=1``) callers get ``None`` and use
CasADi's virtual machine: identical results to round-off, slower.
"""

from __future__ import annotations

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
           "compile_function", "COMPILE_TIMEOUT_S", "MAX_CACHED"]

#: Logger of the compilations (INFO: what is compiled, its size and level, and how long it took;
#: the study commands print it).
LOGGER = logging.getLogger("flexcontrol.compile")
#: Time allowed for one compilation, s.
COMPILE_TIMEOUT_S = 300.0
#: Largest number of libraries kept in the cache directory.
MAX_CACHED = 400

_LOADED: dict[str, object] = {}


def cache_dir() -> Path:
    """Directory of compiled libraries."""
    root = os.environ.get("FLEXCONTROL_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "flexcontrol"


def compiler_available() -> str | None:
    """Path of the C compiler used, or None."""
    if os.environ.get("FLEXCONTROL_NO_COMPILE") == "1":
        return None
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _prune(out: Path) -> None:
    libs = sorted(out.glob("*.so"), key=lambda p: p.stat().st_mtime)
    for old in libs[: max(0, len(libs) - MAX_CACHED)]:
        for p in (old, old.with_suffix(".sha256")):
            try:
                p.unlink()
            except OSError:
                pass


def _valid(lib: Path) -> bool:
    sig = lib.with_suffix(".sha256")
    try:
        return lib.is_file() and sig.is_file() and sig.read_text().strip() == _file_hash(lib)
    except (OSError, UnicodeDecodeError):
        return False


def _remove(path: Path) -> None:
    """Remove a cache entry, whatever it has become (file, link or folder)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def _compile(cc: str, src: str, lib: Path, opt: str) -> None:
    out = lib.parent
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        c_file = Path(tmp, "src.c")
        c_file.write_text(src)
        tmp_lib = Path(tmp, "lib.so")
        _run_compiler([cc, opt, "-shared", "-fPIC", "-o", str(tmp_lib), str(c_file), "-lm"])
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


def _run_compiler(cmd) -> None:
    """Run the compiler in a process group of its own; on a time-out or an interruption end the
    whole group (the driver's ``cc1`` children too) before raising."""
    import signal

    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=COMPILE_TIMEOUT_S)
    except BaseException:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except OSError:
            pass
        proc.wait()
        raise
    if proc.returncode != 0:
        raise subprocess.CalledProcessError(proc.returncode, cmd, out, err)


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

    Returns None without a compiler, or (with one warning) when compilation fails or times out.
    """
    cc = compiler_available()
    if cc is None:
        return None
    opt = optimisation_for(source) if opt is None else opt
    key = hashlib.sha256((source + opt + cc).encode()).hexdigest()[:24]
    lib = cache_dir() / f"{name}_{key}.so"
    try:
        if (lib.exists() or lib.is_symlink()) and not _valid(lib):
            warnings.warn(f"cached library {lib.name} failed its integrity check; rebuilding it",
                          RuntimeWarning, stacklevel=3)
            _remove(lib)
            _remove(lib.with_suffix(".sha256"))
        if not lib.exists():
            started = time.perf_counter()
            LOGGER.info("compiling %s (%d kB of C, %s)", name, len(source) // 1024, opt)
            _compile(cc, source, lib, opt)
            LOGGER.info("compiled %s in %.1f s", name, time.perf_counter() - started)
        else:
            os.utime(lib)
    except (OSError, subprocess.SubprocessError) as err:
        warnings.warn(f"C compilation of {name} failed ({str(err).splitlines()[0][:200]}); using the "
                      "uncompiled path", RuntimeWarning, stacklevel=3)
        return None
    return lib


def load_library(name: str, source: str):
    """:func:`build_library`, then ``ctypes.CDLL`` (one load per library and process), or None."""
    lib = build_library(name, source)
    if lib is None:
        return None
    key = str(lib)
    if key not in _LOADED:
        _LOADED[key] = ctypes.CDLL(key)
    return _LOADED[key]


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

    lib = build_library(fn.name(), casadi_source(fn), opt=opt)
    if lib is None:
        return fn
    key = "external:" + str(lib)
    if key not in _LOADED:
        _LOADED[key] = ca.external(fn.name(), str(lib))
    return _LOADED[key]
