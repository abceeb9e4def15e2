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
    # parameters -> modes -> model
    "Arm": "flexcontrol.model",
    "ArmParameters": "flexcontrol.model",
    "plant_from_spec": "flexcontrol.model",
    "state_map": "flexcontrol.model",
    # simulation
    "simulate": "flexcontrol.sim",
    "Trajectory": "flexcontrol.sim",
    "TorqueProfile": "flexcontrol.sim",
    "LinearStateFeedback": "flexcontrol.sim",
    # linear analysis and designs
    "linearize": "flexcontrol.linear",
    "modal_analysis": "flexcontrol.linear",
    "tip_zeros": "flexcontrol.linear",
    "Design": "flexcontrol.design",
    "design_pd": "flexcontrol.design",
    "design_place": "flexcontrol.design",
    "design_lqr": "flexcontrol.design",
    "design_lqe": "flexcontrol.design",
    "design_lqg": "flexcontrol.design",
    "design_scheduled": "flexcontrol.design",
    "design_shaped": "flexcontrol.design",
    "design_redefined_output": "flexcontrol.design",
    "design_composite": "flexcontrol.design",
    "loop_margins": "flexcontrol.design",
    "verdict": "flexcontrol.design",
    "modal_controllability": "flexcontrol.linear",
    "Manoeuvre": "flexcontrol.design",
    "evaluate": "flexcontrol.design",
    "manoeuvre_metrics": "flexcontrol.design",
    # planning
    "line": "flexcontrol.planning",
    "arc": "flexcontrol.planning",
    "FeedforwardPlan": "flexcontrol.planning",
    "plan_inversion": "flexcontrol.planning",
    # MPC
    "MPCProblem": "flexcontrol.mpc",
    "MPCConstraints": "flexcontrol.mpc",
    "MPCWeights": "flexcontrol.mpc",
    "LinearMPC": "flexcontrol.mpc",
    "NonlinearMPC": "flexcontrol.mpc",
    # the controller registry
    "build_controller": "flexcontrol.controllers",
    "CONTROLLERS": "flexcontrol.controllers",
    # errors
    "ParameterError": "flexcontrol.errors",
    "InputError": "flexcontrol.errors",
    "ModeSolveError": "flexcontrol.errors",
    "ModelValidityError": "flexcontrol.errors",
    "FlexcontrolError": "flexcontrol.errors",
    "FlexcontrolWarning": "flexcontrol.errors",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str):
    if name in _LAZY:
        attr = "build" if name == "build_controller" else name
        return getattr(import_module(_LAZY[name]), attr)
    raise AttributeError(f"module 'flexcontrol' has no attribute {name!r}")


def __dir__():
    return __all__
