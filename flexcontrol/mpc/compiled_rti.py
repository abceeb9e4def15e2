"""The nonlinear MPC's real-time iteration run by its generated C code, in this process.

:func:`compiled_rti` exports a :class:`~flexcontrol.mpc.nonlinear.NonlinearMPC` in ``mode="rti"``
with :func:`~flexcontrol.mpc.codegen_rti.export_rti` (the same linearisation, condensing, QP
layout, DAQP solver, warm start and fallback as the Python controller; their torques agree to
about 1e-12 N m, ``tests/mpc/test_codegen_rti.py``), compiles the project as one library in the
cache (:func:`flexcontrol.model.native.build_library`; DAQP under GCC with the flags of its
Python package, as the project's ``Makefile`` builds it) and calls ``fc_rti_step`` per sample:
the same control law without Python's overhead per step (on the preset arm at 100 Hz, a step
takes about a tenth of the Python controller's time; ``benchmarks/bench_rti.py``).

The generated controller keeps its state in static memory, so each :class:`CompiledRTI` opens a
private copy of the library: several instances, of one design or of several, can run side by
side in one process.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.mpc.factory import build
>>> mpc = build("nmpc-rti", Arm.from_preset(), target=(0.5, 0.5), horizon=5)
>>> law = compiled_rti(mpc)          # doctest: +SKIP
>>> law(0.0, np.zeros(12)).shape     # doctest: +SKIP
(2,)
"""

from __future__ import annotations

import ctypes
import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np

from flexcontrol.errors import InputError

__all__ = ["CompiledRTI", "compiled_rti", "unity_source"]

#: DAQP's compiler flags in its Python package (daqp 0.11.0's setup.py), as GCC's optimize pragma.
_DAQP_PRAGMA = '#pragma GCC optimize ("O3", "associative-math", "no-signed-zeros", "no-trapping-math")\n'
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$', re.MULTILINE)


def unity_source(project: Path) -> str:
    """The exported RTI project in ``project`` as one C translation unit.

    DAQP's sources (compiled with its own flags under GCC), then ``fc_model.c`` and ``fc_rti.c``;
    the project's own headers are inlined once each (system headers are left to the compiler).
    """
    project = Path(project)
    dirs = (project, project / "daqp" / "include")
    seen: set[Path] = set()

    def inline(path: Path) -> str:
        def repl(m):
            name = m.group(1)
            for d in (path.parent, *dirs):
                cand = (d / name).resolve()
                if cand.is_file():
                    if cand in seen:
                        return ""
                    seen.add(cand)
                    return inline(cand)
            raise InputError("include", name, f"is not a file of the exported project ({path.name})")
        return _INCLUDE.sub(repl, path.read_text()) + "\n"

    daqp = "".join(inline(p) for p in sorted((project / "daqp" / "src").glob("*.c")))
    return ("#if defined(__GNUC__) && !defined(__clang__)\n#pragma GCC push_options\n" + _DAQP_PRAGMA + "#endif\n"
            + daqp + "#if defined(__GNUC__) && !defined(__clang__)\n#pragma GCC pop_options\n#endif\n"
            + inline(project / "fc_model.c") + inline(project / "fc_rti.c"))


class CompiledRTI:
    """A real-time iteration controller ``u = law(t, x)`` run by its generated C code.

    Parameters
    ----------
    mpc : NonlinearMPC
        An exportable controller (:func:`~flexcontrol.mpc.codegen_rti.check_exportable`); it is
        not changed (its problem is read).
    library : pathlib.Path
        The compiled project (:func:`compiled_rti` builds it).

    Attributes
    ----------
    fallbacks : int
        Samples since :meth:`reset` whose QP was not solved (the torque came from the fallback:
        the previous plan shifted, then the saturated LQR).
    samples : int
        Controller calls since :meth:`reset`.
    """

    def __init__(self, mpc, library: Path):
        self.problem = mpc.problem
        # beside the library in the cache (a folder libraries load from; a temporary folder may be
        # mounted without execution; not named *.so, which the cache's pruning counts)
        fd, copy = tempfile.mkstemp(prefix=".fc_rti_", suffix=".copy", dir=Path(library).parent)
        os.close(fd)
        try:
            shutil.copyfile(library, copy)
            self._lib = ctypes.CDLL(copy)      # a private copy: its static state is this instance's
        finally:
            os.unlink(copy)
        lib = self._lib
        lib.fc_rti_step.restype = ctypes.c_int
        lib.fc_rti_step.argtypes = [ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p]
        lib.fc_rti_init.restype = ctypes.c_int
        self.reset()

    @property
    def rate(self) -> float:
        """Controller rate, Hz."""
        return self.problem.rate

    @property
    def arm(self):
        """The design model."""
        return self.problem.arm

    @property
    def torque_limit(self):
        """Torque limits (2,) in N m, or None."""
        return self.problem.constraints.torque

    @property
    def controller(self):
        """The control law: this object."""
        return self

    def reset(self) -> None:
        """Start a new manoeuvre: forget the plan, the warm start, the torque and the set-point transition."""
        if self._lib.fc_rti_init() != 0:
            from flexcontrol.errors import FlexcontrolError

            raise FlexcontrolError("the generated RTI controller could not allocate its QP solver's memory")
        self.fallbacks = self.samples = 0

    def __call__(self, t: float, x) -> np.ndarray:
        """Torques (2,), N m, for state ``x`` (q then qd: rad, m, rad/s, m/s) at time ``t`` s."""
        if not (isinstance(t, (int, float, np.floating)) and np.isfinite(t)):
            raise InputError("t", t, "must be a finite time in s")
        x = np.ascontiguousarray(x, dtype=float).ravel()
        if x.shape != (self.problem.nx,):
            raise InputError("x", x.shape, f"must be the full state ({self.problem.nx} values)")
        u = np.empty(2)
        status = self._lib.fc_rti_step(float(t), x.ctypes.data, u.ctypes.data)
        self.samples += 1
        self.fallbacks += int(status != 0)
        return u


def compiled_rti(mpc) -> CompiledRTI | None:
    """:class:`CompiledRTI` of ``mpc`` (compiled once per design into the cache), or None without
    a C compiler.

    Raises
    ------
    InputError
        ``mpc`` cannot be exported (:func:`~flexcontrol.mpc.codegen_rti.check_exportable`).
    """
    from flexcontrol.model.native import build_library
    from flexcontrol.mpc.codegen_rti import check_exportable, export_rti

    check_exportable(mpc)
    with tempfile.TemporaryDirectory() as tmp:
        export_rti(mpc, tmp)
        source = unity_source(Path(tmp))
    library = build_library("fc_rti", source, opt="-O3")
    return None if library is None else CompiledRTI(mpc, library)
