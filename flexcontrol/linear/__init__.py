"""Linearisation about configurations, modal analysis and torque-to-tip zeros."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "linearize": ".system",
    "linearize_matrices": ".system",
    "LinearModel": ".system",
    "modal_analysis": ".system",
    "tip_zeros": ".system",
})
