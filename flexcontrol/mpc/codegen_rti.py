"""Generated C code of the nonlinear MPC's real-time iteration (RTI) on DAQP.

:func:`export_rti` writes a self-contained C99 project for a :class:`~flexcontrol.mpc.nonlinear.NonlinearMPC`
in ``mode="rti"`` on the DAQP QP solver (:class:`~flexcontrol.mpc.dense.DenseQP`, the default):

* ``fc_model.c`` / ``fc_model.h``: CasADi's generated code of the model's ODE with its Jacobian,
  and on it the one-sample RK4 shooting map with its exact Jacobians, ``(x, u) -> (x_next, A, B)``
  (the same ``rk4_steps`` and the same C as the Python controller's,
  :mod:`flexcontrol.mpc.shooting_batch`), and of the model's explicit dynamics
  ``(x, u) -> dx/dt`` and tip position (the plant of ``mpc_loop``; ``fc_plant_data.h`` and ``fc_loop.h``, shared with the linear MPC's export:
  :mod:`flexcontrol.mpc.codegen_common`);
* ``fc_rti.c`` / ``fc_rti.h``: condensing, QP data, DAQP solve, shift and fallback in plain C
  (static memory; ``init``, ``prepare``, ``feedback``, ``shift``, ``step``);
* ``fc_rti_data.h``: the problem's constants (weights, terminal weight, bounds, LQR gain,
  reference and set-point transition, solver settings);
* ``daqp/``: DAQP 0.11.0's C sources (MIT licence, ``daqp/LICENSE``), the solver the Python
  controller runs, with the same settings and the same active-set warm start;
* ``mpc_loop.c`` (closed loop on the design model with step-time statistics), ``mpc_replay.c``
  (torques for a CSV of sampled states), a ``Makefile`` and a ``README.md``.

The generated controller makes the same computation as the Python controller (same
linearisation, condensing, QP layout, solver and warm start), so both give the same torques to
round-off (about 1e-12 N m on the preset arm; ``tests/mpc/test_codegen_rti.py``).

Examples
--------
>>> import tempfile
>>> from flexcontrol import Arm
>>> from flexcontrol.mpc.factory import build
>>> mpc = build("nmpc-rti", Arm.from_preset(), target=(0.5, 0.5), horizon=5)
>>> files = export_rti(mpc, tempfile.mkdtemp())
>>> sorted(p.name for p in files if p.suffix == ".h")
['fc_loop.h', 'fc_model.h', 'fc_plant_data.h', 'fc_rti.h', 'fc_rti_data.h']
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.mpc.codegen_common import (c_array, copy_loop_header, no_gravity, plant_functions, plant_header,
                                            write_model)

__all__ = ["check_exportable", "export_rti", "template_dir", "daqp_dir"]

#: Hand-written C files of the project, copied as they are.
TEMPLATES = ("fc_rti.c", "fc_rti.h", "mpc_loop.c", "mpc_replay.c", "Makefile", "README.md")
#: Plant integration: RK4 steps of the closed loop's plant per controller RK4 step.
PLANT_REFINEMENT = 4


def template_dir() -> Path:
    """Directory of the hand-written C templates (``fc_rti.c``, ``mpc_loop.c``, ...)."""
    return Path(__file__).parent / "c_rti"


def daqp_dir() -> Path:
    """Directory of the vendored DAQP 0.11.0 sources (``src/``, ``include/``, ``LICENSE``)."""
    return Path(__file__).parent / "c_daqp"


def check_exportable(mpc) -> None:
    """Raise :class:`InputError` unless :func:`export_rti` can translate ``mpc``.

    It must be a :class:`NonlinearMPC` in ``"rti"`` mode with one SQP step per sample, on DAQP,
    tracking the joints to a rest target, without a torque-rate limit, with a quintic or step
    set-point transition (or none).
    """
    from flexcontrol.mpc.dense import DenseQP
    from flexcontrol.mpc.nonlinear import NonlinearMPC

    if not isinstance(mpc, NonlinearMPC) or mpc.mode != "rti":
        raise InputError("mpc", type(mpc).__name__, "must be a NonlinearMPC in mode 'rti'")
    if mpc.sqp_iterations != 1:
        raise InputError("mpc.sqp_iterations", mpc.sqp_iterations, "must be 1 for export (one SQP step per sample)")
    if not isinstance(mpc._qp, DenseQP):
        raise InputError("qp_solver", type(mpc._qp).__name__, "must be DAQP (qp_solver='daqp' or 'auto') for export")
    p = mpc.problem
    no_gravity(p.arm)
    if p.output != "joints":
        raise InputError("output", p.output, "must be 'joints' for export")
    if p.x_ref.shape[0] != 1:
        raise InputError("x_ref", p.x_ref.shape, "must be one rest target for export")
    if p.constraints.torque_rate is not None:
        raise InputError("constraints.torque_rate", p.constraints.torque_rate, "must be None for export")
    tr = p.transition
    if tr is not None and (tr.delay_table is not None or tr.profile not in ("quintic", "step")):
        raise InputError("transition", tr.profile, "must be a quintic or step profile without a delay table")


def _bound_data(qp):
    """Bound groups: (first row, rows per stage, first row of C) and the stacked C, lower, upper."""
    row0, m, c0, C, lo, hi = [], [], [], [], [], []
    n = 0
    for nm, blo, bhi, _, Cg in qp.bounds:
        row0.append(qp.row_of[nm])
        m.append(Cg.shape[0])
        c0.append(n)
        n += Cg.shape[0]
        C.append(Cg)
        lo.append(blo)
        hi.append(bhi)
    if not C:
        return [0], [0], [0], np.zeros((1, qp.nx)), [0.0], [0.0], 0
    return row0, m, c0, np.vstack(C), np.concatenate(lo), np.concatenate(hi), len(row0)


def _transition_data(p) -> str:
    tr = p.transition
    if tr is None:
        return ("#define FC_HAS_TRANSITION 0\n#define FC_TR_QUINTIC 1\n#define FC_TR_NIMP 1\n#define FC_TR_STRETCH 0\n"
                + c_array("fc_tr_amp", [1.0]) + c_array("fc_tr_delay", [0.0])
                + "static const double fc_tr_duration = 1.0;\n" + c_array("fc_tr_dpr", np.zeros(4))
                + c_array("fc_tr_allowed", np.ones(2)))
    stretch = tr.profile != "step" and tr.deflection_per_rad is not None and tr.allowed_deflection is not None
    dpr = np.asarray(tr.deflection_per_rad, float) if stretch else np.zeros((2, 2))
    allowed = np.asarray(tr.allowed_deflection, float) if stretch else np.ones(2)
    return (f"#define FC_HAS_TRANSITION 1\n#define FC_TR_QUINTIC {int(tr.profile == 'quintic')}\n"
            f"#define FC_TR_NIMP {len(tr.amplitudes)}\n#define FC_TR_STRETCH {int(stretch)}\n"
            + c_array("fc_tr_amp", tr.amplitudes) + c_array("fc_tr_delay", tr.delays)
            + f"static const double fc_tr_duration = {float(tr.duration):.17g};\n"
            + c_array("fc_tr_dpr", dpr) + c_array("fc_tr_allowed", allowed))


def _data_header(mpc, sizes) -> str:
    p, qp = mpc.problem, mpc._qp
    c = p.constraints
    row0, m, c0, Cb, blo, bhi, nbg = _bound_data(qp)
    grp_row0, grp_m = zip(*[(r, k) for r, k in qp.groups if k])
    umax = np.zeros(2) if qp.umax is None else qp.umax
    rho = 0.5 / c.penalty_quadratic if c.penalty_quadratic else 1e6
    parts = [
        f"#define FC_NX {p.nx}\n#define FC_N {p.horizon}\n#define FC_NV {qp.nv}\n#define FC_NROWS {qp.nrows}\n"
        f"#define FC_RATE {float(p.rate):.17g}\n#define FC_DT {float(p.dt):.17g}\n"
        f"#define FC_REG {float(qp.reg):.17g}\n#define FC_HAS_UMAX {int(qp.umax is not None)}\n"
        f"#define FC_NBG {nbg}\n#define FC_NGROUP {len(grp_row0)}\n"
        f"#define FC_ITER_LIMIT {int(qp._iter_limit)}\n#define FC_TIME_LIMIT {float(qp._time_limit):.17g}\n"
        f"#define FC_RK4_STEPS {mpc.rk4_steps}\n",
        "".join(f"#define FC_RK4_SZ_{k.upper()} {v}\n" for k, v in sizes.items()),
        c_array("fc_W", p.cost_weight), c_array("fc_P", p.terminal), c_array("fc_Hu", qp.Hu),
        c_array("fc_Fu", qp.Fu), c_array("fc_Fd", qp.Fd),
        c_array("fc_Cb", Cb), c_array("fc_blo", blo), c_array("fc_bhi", bhi),
        c_array("fc_bg_row0", row0, "int"), c_array("fc_bg_m", m, "int"), c_array("fc_bg_c0", c0, "int"),
        c_array("fc_grp_row0", grp_row0, "int"), c_array("fc_grp_m", grp_m, "int"),
        c_array("fc_sense0", qp.sense0, "int"),
        f"static const double fc_rho_soft = {rho:.17g};\nstatic const double fc_w_soft = {float(c.penalty):.17g};\n",
        c_array("fc_K", p.lqr_gain), c_array("fc_umax", umax),
        c_array("fc_xref", p.x_ref[-1]), c_array("fc_uref", p.u_ref[-1]),
        _transition_data(p),
    ]
    return ("/* Data of the RTI controller (generated by flexcontrol; see README.md). */\n"
            "#ifndef FC_RTI_DATA_H\n#define FC_RTI_DATA_H\n#include <math.h>\n" + "".join(parts) + "#endif\n")


def _model_code(mpc, out: Path) -> dict:
    """Write ``fc_model.c``/``.h`` (the model's ODE and its Jacobian, the RK4 map with its dense
    Jacobians built on them, the plant's model and tip); work sizes."""
    from flexcontrol.mpc.shooting_batch import SENSITIVITY_C, ode_jacobian_function, size_macros

    p = mpc.problem
    G, kinematic = ode_jacobian_function(p.arm)
    sizes = write_model(out, [G, *plant_functions(p.arm)])
    sizes["arg"], sizes["res"] = max(sizes["arg"], 2), max(sizes["res"], 3)
    signature = "int fc_rk4_step(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)"
    step = (f"\n/* The RK4 shooting map of the controller ({mpc.rk4_steps} steps over {float(p.dt):.17g} s, the "
            "torque held) with its exact Jacobians: (x, u) -> (x_next, A, B), A and B dense column-major. */\n"
            + size_macros(p.nx, kinematic) + SENSITIVITY_C
            + f"{signature} {{\n  casadi_real S[FC_NX * FC_NZ];\n  int i;\n  (void)mem;\n"
            f"  if (fc_rk4_sens({mpc.rk4_steps}, {float(p.dt):.17g}, arg[0], arg[1], res[0], S, iw, w)) return 1;\n"
            "  for (i = 0; i < FC_NX * FC_NX; ++i) res[1][i] = S[i];\n"
            "  for (i = 0; i < FC_NX * FC_NU; ++i) res[2][i] = S[FC_NX * FC_NX + i];\n"
            "  return 0;\n}\n#undef FC_NX\n#undef FC_NU\n#undef FC_NZ\n#undef FC_NR\n#undef FC_KIN\n")
    with open(out / "fc_model.c", "a") as fh:
        fh.write(step)
    header = (out / "fc_model.h").read_text()
    mark = "#ifdef __cplusplus\n} /* extern \"C\" */"
    (out / "fc_model.h").write_text(header.replace(mark, f"{signature};\n{mark}", 1) if mark in header
                                    else header + f"{signature};\n")
    return sizes


def export_rti(mpc, out) -> list[Path]:
    """Write the C project of ``mpc`` (see :func:`check_exportable`) to directory ``out``.

    ``out`` is created (with its parents) if missing; existing files of the project are
    overwritten. Returns the top-level files written (DAQP's sources are under ``daqp/``). The
    Python controller ``mpc`` is reset, so that it and the generated code start alike.
    """
    check_exportable(mpc)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sizes = _model_code(mpc, out)
    (out / "fc_rti_data.h").write_text(_data_header(mpc, sizes))
    p = mpc.problem
    (out / "fc_plant_data.h").write_text(plant_header(p.arm, x_ref=p.x_ref[-1], rate=p.rate,
                                                      substeps=PLANT_REFINEMENT * mpc.rk4_steps, sizes=sizes))
    copy_loop_header(out)
    src = template_dir()
    for name in TEMPLATES:
        shutil.copyfile(src / name, out / name)
    dq = out / "daqp"
    for sub in ("src", "include"):
        shutil.copytree(daqp_dir() / sub, dq / sub, dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copyfile(daqp_dir() / "LICENSE", dq / "LICENSE")
    mpc.reset()
    return sorted(out / n for n in (*TEMPLATES, "fc_rti_data.h", "fc_model.c", "fc_model.h", "fc_plant_data.h",
                                    "fc_loop.h"))
