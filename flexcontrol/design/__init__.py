"""Linear designs (PD, pole placement, LQR, LQE/LQG, scheduling), margins and manoeuvre metrics."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "Design": ".laws",
    "design_pd": ".laws",
    "design_place": ".laws",
    "design_lqr": ".laws",
    "design_lqe": ".laws",
    "design_lqg": ".laws",
    "design_scheduled": ".laws",
    "loop_margins": ".laws",
    "Manoeuvre": ".metrics",
    "evaluate": ".metrics",
    "manoeuvre_metrics": ".metrics",
})
