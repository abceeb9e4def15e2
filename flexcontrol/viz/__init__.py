"""Figures and animations of arms, trajectories and analyses."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "plot_trajectory": ".plotting",
    "save_figure": ".plotting",
    "color_for": ".plotting",
    "animate": ".animation",
})
