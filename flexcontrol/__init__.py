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
    "Arm": "flexcontrol.model",
    "ArmParameters": "flexcontrol.parameters",
    "simulate": "flexcontrol.simulation",
    "Trajectory": "flexcontrol.trajectory",
    "ParameterError": "flexcontrol.errors",
    "InputError": "flexcontrol.errors",
    "ModeSolveError": "flexcontrol.errors",
    "ModelValidityError": "flexcontrol.errors",
    "FlexcontrolError": "flexcontrol.errors",
    "FlexcontrolWarning": "flexcontrol.errors",
    "LinearStateFeedback": "flexcontrol.controllers",
    "linearize": "flexcontrol.linearize",
    "modal_analysis": "flexcontrol.linearize",
    "tip_zeros": "flexcontrol.linearize",
    "design_pd": "flexcontrol.designs",
    "design_place": "flexcontrol.designs",
    "design_lqr": "flexcontrol.designs",
    "design_lqe": "flexcontrol.designs",
    "design_lqg": "flexcontrol.designs",
    "design_scheduled": "flexcontrol.designs",
    "evaluate": "flexcontrol.metrics",
    "LinearMPC": "flexcontrol.mpc_linear",
    "NonlinearMPC": "flexcontrol.mpc_nonlinear",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'flexcontrol' has no attribute {name!r}")


def __dir__():
    return __all__
