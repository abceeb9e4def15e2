"""Compiled model functions: CasADi-generated C, built once and cached on disk.

:func:`compile_function` writes a CasADi function as C, compiles it with the system C compiler
(``$CC``, default ``cc``) at ``-O3`` into a shared library under the cache directory
(``$FLEXCONTROL_CACHE`` or ``~/.cache/flexcontrol``), and loads it with ``casadi.external``.
Libraries are keyed by the SHA-256 of the generated source, so a changed model or parameter set
builds a new library and an unchanged one is reused across runs.

Where no C compiler is available (or ``FLEXCONTROL_NO_COMPILE=1``) the CasADi function is used
as is, evaluated by CasADi's virtual machine: the results are identical to round-off, and
evaluation is about 1.8 times slower including the numpy/CasADi conversions and about 4.5
times slower for the kernel alone (``benchmarks/bench_model.py`` prints both).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

__all__ = ["compile_function", "cache_dir", "compiler_available"]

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


def compile_function(fn, *, opt: str = "-O3"):
    """Return a compiled equivalent of CasADi function ``fn`` (or ``fn`` itself as fallback).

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

    cc = compiler_available()
    if cc is None:
        return fn
    with tempfile.TemporaryDirectory() as tmp:
        cname = f"{fn.name()}.c"
        cg = ca.CodeGenerator(cname, {"with_header": False})
        cg.add(fn)
        cg.generate(tmp + os.sep)
        src = Path(tmp, cname).read_text()
        key = hashlib.sha256((src + opt + cc).encode()).hexdigest()[:20]
        if key in _LOADED:
            return _LOADED[key]
        out_dir = cache_dir()
        lib = out_dir / f"{fn.name()}_{key}.so"
        if not lib.exists():
            try:
                out_dir.mkdir(parents=True, exist_ok=True)
                tmp_lib = Path(tmp, lib.name)
                subprocess.run([cc, opt, "-shared", "-fPIC", "-o", str(tmp_lib), str(Path(tmp, cname)), "-lm"],
                               check=True, capture_output=True, timeout=300)
                # atomic publish: another process may be compiling the same library
                fd, staged = tempfile.mkstemp(dir=out_dir, suffix=".so.tmp")
                os.close(fd)
                shutil.copyfile(tmp_lib, staged)
                os.replace(staged, lib)
            except (OSError, subprocess.SubprocessError) as err:
                warnings.warn(f"C compilation of {fn.name()} failed ({err}); using CasADi's virtual machine",
                              RuntimeWarning, stacklevel=2)
                return fn
    compiled = ca.external(fn.name(), str(lib))
    _LOADED[key] = compiled
    return compiled
