"""The arm as an FMI 2.0 FMU (model exchange and co-simulation), compiled for this host.

:func:`build_fmu` generates the C code of the arm's CasADi functions (the ODE, the outputs and
the inertia matrix), appends the simulator's own integrator driver
(``flexcontrol/sim/driver.c``: DOP853 with SciPy's tableau and step control, and
RK4) and the FMI 2.0 interface (``fmi2_arm.c``), compiles the translation unit with the system C
compiler into ``binaries/<platform>/<id>.so`` and zips it with ``modelDescription.xml`` and the
sources. Running the FMU needs no Python.

The co-simulation interface integrates each communication step with the torque held, exactly as
:func:`flexcontrol.simulate` integrates each output interval (DOP853 with ``rtol``/``atol``, the
step size carried across steps; or RK4 with ``rk4_substeps`` steps). A state outside the model's
validity region (non-finite, tip deflection above ``max_deflection`` times the link length, B(q)
not positive definite) ends the step with ``fmi2Error`` and a log message starting
``model-invalid:``.

Examples
--------
>>> import pathlib, tempfile
>>> from flexcontrol import Arm
>>> from flexcontrol.export.fmu import build_fmu
>>> with tempfile.TemporaryDirectory() as tmp:
...     res = build_fmu(Arm.from_preset(), pathlib.Path(tmp) / "arm.fmu")
>>> res.success, res.inputs, res.outputs[:4]
(True, ('tau1', 'tau2'), ('theta1', 'theta2', 'tip_x', 'tip_y'))
"""

from __future__ import annotations

import hashlib
import platform
import re
import time
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexcontrol.errors import FlexcontrolError, InputError
from flexcontrol.model.arm import DEFAULT_MAX_DEFLECTION
from flexcontrol.sim.status import with_status_enum

__all__ = ["build_fmu", "generate_source", "FMUBuild", "FMUBuildError", "HEADERS"]

_HERE = Path(__file__).parent
#: The FMI 2.0 standard headers shipped with the package (2-clause BSD, Modelica Association).
HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")


class FMUBuildError(FlexcontrolError, RuntimeError):
    """The FMU could not be built (no C compiler, unsupported platform, compiler error)."""


@dataclass(frozen=True)
class FMUBuild:
    """Result of :func:`build_fmu`.

    Attributes
    ----------
    path : Path
        The ``.fmu`` file written.
    model_identifier, guid : str
        FMI model identifier (name of the shared library) and GUID.
    platform : str
        FMI platform folder of the binary (``linux64``, ``darwin64``).
    size_bytes : int
        Size of the FMU file, bytes.
    build_seconds : float
        Wall time of code generation, compilation and packaging, s.
    inputs, outputs, states : tuple of str
        Variable names of the model description.
    success, status, message
        Always True / "success" for a returned build (failures raise :class:`FMUBuildError`).
    """

    path: Path
    model_identifier: str
    guid: str
    platform: str
    size_bytes: int
    build_seconds: float
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    states: tuple[str, ...]
    success: bool = True
    status: str = "success"
    message: str = "FMU built"


def _platform() -> tuple[str, str]:
    system, machine = platform.system(), platform.machine().lower()
    if system == "Linux" and machine in ("x86_64", "amd64"):
        return "linux64", ".so"
    if system == "Darwin":
        return "darwin64", ".dylib"
    raise FMUBuildError(f"platform {system}/{machine} has no FMI 2.0 binary folder this builder supports "
                        "(linux64, darwin64); compile sources/ in the FMU with the host's tools")


def _functions(arm):
    """CasADi functions fc_ode(x, u), fc_out(x), fc_mass(q) of the arm (SX)."""
    import casadi as ca

    from flexcontrol.linear.system import root_curvature_matrix

    nq = arm.nq
    n1 = arm.modes[0].n
    x = ca.SX.sym("x", 2 * nq)
    u = ca.SX.sym("u", 2)
    q = x[:nq]
    ode = ca.Function("fc_ode", [x, u], [ca.densify(arm.casadi_function("ode")(x, u))], ["x", "u"], ["xdot"])
    tip = arm.casadi_function("tip_position")(q)
    kappa = ca.mtimes(ca.DM(root_curvature_matrix(arm)), q)
    w1 = ca.dot(ca.DM(np.asarray(arm.modes[0].phi_e)), q[2:2 + n1])
    w2 = ca.dot(ca.DM(np.asarray(arm.modes[1].phi_e)), q[2 + n1:])
    y = ca.vertcat(q[0], q[1], tip, kappa, w1, w2)
    out = ca.Function("fc_out", [x], [ca.densify(y)], ["x"], ["y"])
    qs = ca.SX.sym("q", nq)
    mass = ca.Function("fc_mass", [qs], [ca.densify(arm.casadi_function("mass_matrix")(qs))], ["q"], ["B"])
    return ode, out, mass


def _dependencies(arm, variables) -> dict[str, tuple[int, ...]]:
    """Structural dependencies of the outputs and state derivatives on states and inputs.

    From the sparsity of the CasADi Jacobians: no output depends on the torques (no direct
    feedthrough, so closing a loop around the FMU makes no algebraic loop).
    """
    import casadi as ca

    ode, out, _ = _functions(arm)
    idx = {v.name: i + 1 for i, v in enumerate(variables)}
    nx = 2 * arm.nq
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", 2)
    known = list(range(1, nx + 1)) + [idx["tau1"], idx["tau2"]]  # the states come first
    deps: dict[str, tuple[int, ...]] = {}
    for expr, names in ((ode(x, u), [v.name for v in variables if v.derivative is not None]),
                        (out(x), [v.name for v in variables if v.causality == "output"])):
        rows, cols = ca.jacobian(expr, ca.vertcat(x, u)).sparsity().get_triplet()
        for r, name in enumerate(names):
            deps[name] = tuple(sorted(known[c] for rr, c in zip(rows, cols) if rr == r))
    return deps


def _carr(name: str, values) -> str:
    vals = ", ".join(repr(float(v)) for v in np.ravel(values))
    return f"static const double {name}[] = {{{vals}}};"


def _headers() -> str:
    """The three FMI 2.0 headers as one block (their mutual includes removed)."""
    parts = []
    for h in ("fmi2TypesPlatform.h", "fmi2FunctionTypes.h", "fmi2Functions.h"):
        text = (_HERE / h).read_text()
        parts.append(re.sub(r'^#include "fmi2[A-Za-z]+\.h"\s*$', "", text, flags=re.M))
    return "\n".join(parts)


def generate_source(arm, *, x0, max_deflection: float) -> str:
    """The FMU's self-contained C translation unit, without its GUID definition.

    Order: system headers, the FMI 2.0 headers, then (hidden from the library's exported
    symbols, so that several FMUs can share a process) the generated model functions, the
    simulator's driver ``flexcontrol/sim/driver.c``, the constants and ``fmi2_arm.c``.
    """
    from importlib import resources

    from flexcontrol.export.fmu_description import OUTPUTS
    from flexcontrol.model.native import casadi_source

    ode, out, mass = _functions(arm)
    driver = with_status_enum(resources.files("flexcontrol.sim").joinpath("driver.c").read_text())
    phie = np.concatenate([arm.modes[0].phi_e, arm.modes[1].phi_e])
    consts = [
        f"#define FC_NQ {arm.nq}", f"#define FC_NX {2 * arm.nq}", f"#define FC_NY {len(OUTPUTS)}",
        f"#define FC_N1 {arm.modes[0].n}", f"#define FC_NPHI {len(phie)}",
        f"#define FC_MAX_DEFL {float(max_deflection)!r}",
        _carr("FC_PHIE", phie), _carr("FC_LEN", arm.lengths), _carr("FC_X0", x0),
    ]
    for tag, f in (("ODE", ode), ("OUT", out), ("MASS", mass)):
        consts += [f"#define FC_{tag}_SZ_ARG {max(f.sz_arg(), 2)}", f"#define FC_{tag}_SZ_RES {f.sz_res()}",
                   f"#define FC_{tag}_SZ_IW {f.sz_iw()}", f"#define FC_{tag}_SZ_W {f.sz_w()}"]
    head = (f"/* FMI 2.0 FMU of the flexible arm '{arm.parameters.name}' ({arm.nq} coordinates), generated by "
            "flexcontrol: self-contained, compile with  cc -O2 -shared -fPIC -o <id>.so <id>.c -lm  */\n"
            "#include <math.h>\n#include <stdarg.h>\n#include <stddef.h>\n#include <stdio.h>\n"
            "#include <stdlib.h>\n#include <string.h>\n")
    hidden = "#if defined(__GNUC__)\n#pragma GCC visibility push(hidden)\n#endif\n"
    wrapper = (_HERE / "fmi2_arm.c").read_text()
    return "\n".join([head, _headers(), "/* @GUID@ */", hidden, casadi_source(ode, out, mass),
                      "/* ---- integrator driver (flexcontrol/sim/driver.c) ---- */", driver,
                      "/* ---- constants ---- */", *consts, wrapper])


def _compile(name: str, src: str) -> Path:
    """The shared library of ``src``, through the package's compile-and-load path (cached)."""
    from flexcontrol.model.native import build_library, compiler_available

    if compiler_available() is None:
        raise FMUBuildError("no C compiler (set CC, or unset FLEXCONTROL_NO_COMPILE): the FMU needs a binary")
    from flexcontrol.errors import CompileError

    try:
        lib = build_library(name, src)
    except CompileError as err:
        raise FMUBuildError(f"the FMU's binary: {err}") from None
    if lib is None:  # pragma: no cover - compiler_available() said there is one
        raise FMUBuildError("C compilation of the FMU failed: no library")
    return lib


def _arm_state(arm, q0, qd0) -> np.ndarray:
    nq = arm.nq
    x0 = np.zeros(2 * nq)
    for name, v, sl in (("q0", q0, slice(0, nq)), ("qd0", qd0, slice(nq, 2 * nq))):
        if v is None:
            continue
        a = np.asarray(v, dtype=float).ravel()
        if a.shape != (nq,) or not np.all(np.isfinite(a)):
            raise InputError(name, np.asarray(v).tolist(), f"must be {nq} finite numbers")
        x0[sl] = a
    return x0


def build_fmu(arm, path, *, model_identifier: str = "flexarm", q0=None, qd0=None,
              max_deflection: float = DEFAULT_MAX_DEFLECTION) -> FMUBuild:
    """Build an FMI 2.0 FMU (model exchange and co-simulation) of ``arm`` for this host.

    Parameters
    ----------
    arm : Arm
        The arm (any parameters, mode count and model kind with the usual CasADi functions).
    path : str or Path
        The ``.fmu`` file to write (its folder must exist).
    model_identifier : str
        FMI model identifier: a C identifier, the name of the shared library.
    q0, qd0 : array_like, shape (nq,), optional
        Start values of the coordinates (rad, m) and rates (rad/s, m/s); default at rest, zero.
    max_deflection : float
        Default of the ``max_deflection`` parameter (tip deflection over link length).

    Returns
    -------
    FMUBuild
        Path, identifier, GUID, size (bytes), build time (s) and variable names.

    Raises
    ------
    FMUBuildError
        No C compiler, unsupported platform, or the compilation failed.
    """
    from flexcontrol import __version__
    from flexcontrol.export.fmu_description import arm_variables, model_description
    from flexcontrol.model.arm import Arm

    started = time.perf_counter()
    if not isinstance(arm, Arm):
        raise InputError("arm", type(arm).__name__, "must be an Arm")
    for key in ("actuator1", "actuator2"):  # the FMU's inputs are the joint torques themselves
        if getattr(arm.parameters, key).current_bandwidth is not None:
            raise InputError(f"parameters.{key}.current_bandwidth", getattr(arm.parameters, key).current_bandwidth,
                             "is not modelled by the FMU (its inputs are the joint torques); export the arm without it")
    if not isinstance(model_identifier, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,63}", model_identifier):
        raise InputError("model_identifier", model_identifier, "must be a C identifier")
    if isinstance(max_deflection, bool) or not isinstance(max_deflection, (int, float)) \
            or not 0 < max_deflection < np.inf:
        raise InputError("max_deflection", max_deflection, "must be a finite number > 0")
    path = Path(path)
    if not path.parent.is_dir():
        raise InputError("path", str(path), "must be in an existing folder")
    plat, ext = _platform()
    x0 = _arm_state(arm, q0, qd0)
    body = generate_source(arm, x0=x0, max_deflection=max_deflection)
    guid = "{" + str(uuid.UUID(hashlib.sha256(body.encode()).hexdigest()[:32])) + "}"
    src = body.replace("/* @GUID@ */", f'#define FC_GUID "{guid}"', 1)
    lib = _compile(f"fc_fmu_{model_identifier}", src)
    variables = arm_variables(arm.state_names, x0, rtol=1e-8, atol=1e-10, max_deflection=max_deflection)
    kind = getattr(arm, "model", "explicit")
    desc = (f"planar two-link flexible arm '{arm.parameters.name}', {kind} model, modes {arm.parameters.n_modes}; "
            "inputs joint torques (N m)")
    c_name = f"{model_identifier}.c"
    xml = model_description(variables, model_name=f"flexarm_{arm.parameters.name}", model_identifier=model_identifier,
                            guid=guid, description=desc, version=__version__, sources=(c_name,),
                            dependencies=_dependencies(arm, variables))
    staged = path.with_name(path.name + ".tmp")
    try:
        with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", xml)
            z.write(lib, f"binaries/{plat}/{model_identifier}{ext}")
            z.writestr(f"sources/{c_name}", src)
        staged.replace(path)
    finally:
        staged.unlink(missing_ok=True)
    return FMUBuild(
        path=path, model_identifier=model_identifier, guid=guid, platform=plat, size_bytes=path.stat().st_size,
        build_seconds=time.perf_counter() - started,
        inputs=tuple(v.name for v in variables if v.causality == "input"),
        outputs=tuple(v.name for v in variables if v.causality == "output"),
        states=tuple(v.name for v in variables if v.causality == "local" and v.derivative is None),
    )
