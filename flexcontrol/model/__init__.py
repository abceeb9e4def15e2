"""Parameters -> assumed modes -> the explicit and exact models of the arm (first layer of the data flow)."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "ArmParameters": ".parameters",
    "Link": ".parameters",
    "Hub": ".parameters",
    "Payload": ".parameters",
    "Limits": ".parameters",
    "LinkModes": ".modes",
    "clamped_mass_modes": ".modes",
    "Arm": ".arm",
    "MODELS": ".arm",
    "state_map": ".plant",
    "plant_from_spec": ".plant",
    "with_modes": ".plant",
    "definite_range": ".validity",
    "LagrangianModel": ".derivation",
    "JointFriction": ".loads",
    "static_equilibrium": ".loads",
})
