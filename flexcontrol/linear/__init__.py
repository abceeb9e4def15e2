"""Linearisation about configurations, modal analysis and torque-to-tip zeros."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "OUTPUT_GROUPS": ".system",
    "LinearModel": ".system",
    "linearize": ".system",
    "linearize_matrices": ".system",
    "equilibrium_state": ".system",
    "check_configuration": ".system",
    "ModalResult": ".modal",
    "modal_analysis": ".modal",
    "ModalControllability": ".modal",
    "modal_controllability": ".modal",
    "joint_effective_inertia": ".modal",
    "RotationResult": ".rotation",
    "steady_rotation": ".rotation",
    "rotating_frequencies": ".rotation",
    "ZerosResult": ".zeros",
    "invariant_zeros": ".zeros",
    "tip_zeros": ".zeros",
})
