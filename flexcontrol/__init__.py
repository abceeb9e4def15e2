"""flexcontrol: modelling, simulation and control design for planar two-link flexible arms.

The public entry points are :class:`Arm` (parameters -> modes -> explicit model) and
:func:`simulate` (the nonlinear simulator). Heavy optional parts (CasADi code generation, MPC,
reports) are imported lazily.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("flexcontrol")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0"

_LAZY = {
    "Arm": "flexcontrol.model.arm",
    "ArmParameters": "flexcontrol.model.parameters",
    "simulate": "flexcontrol.sim.simulator",
    "Trajectory": "flexcontrol.sim.trajectory",
    "ParameterError": "flexcontrol.errors",
    "InputError": "flexcontrol.errors",
    "ModeSolveError": "flexcontrol.errors",
    "ModelValidityError": "flexcontrol.errors",
    "FlexcontrolError": "flexcontrol.errors",
    "FlexcontrolWarning": "flexcontrol.errors",
    "LinearStateFeedback": "flexcontrol.sim.feedback",
    "linearize": "flexcontrol.linear.system",
    "modal_analysis": "flexcontrol.linear.system",
    "tip_zeros": "flexcontrol.linear.system",
    "design_pd": "flexcontrol.design.laws",
    "design_place": "flexcontrol.design.laws",
    "design_lqr": "flexcontrol.design.laws",
    "design_lqe": "flexcontrol.design.laws",
    "design_lqg": "flexcontrol.design.laws",
    "design_scheduled": "flexcontrol.design.laws",
    "evaluate": "flexcontrol.design.metrics",
    "LinearMPC": "flexcontrol.mpc.linear",
    "NonlinearMPC": "flexcontrol.mpc.nonlinear",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'flexcontrol' has no attribute {name!r}")


def __dir__():
    return __all__
