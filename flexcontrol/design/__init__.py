"""Linear designs (PD, pole placement, LQR, LQE/LQG, scheduling), margins and manoeuvre metrics."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "Design": ".base",
    "ScheduledDesign": ".base",
    "LoopModel": ".base",
    "design_pd": ".pd",
    "placement_poles": ".placement",
    "design_place": ".placement",
    "default_weights": ".lqr",
    "SetpointTransition": ".setpoint",
    "SetpointFeedback": ".setpoint",
    "IntegralStateFeedback": ".lqr",
    "design_lqr": ".lqr",
    "DEFAULT_NOISE": ".estimation",
    "Estimator": ".estimation",
    "LQGController": ".estimation",
    "measurement_model": ".estimation",
    "design_lqe": ".estimation",
    "design_lqg": ".estimation",
    "ScheduledFeedback": ".scheduling",
    "design_scheduled": ".scheduling",
    "ChannelMargins": ".margins",
    "MarginsResult": ".margins",
    "loop_margins": ".margins",
    "Manoeuvre": ".metrics",
    "MetricsResult": ".metrics",
    "evaluate": ".metrics",
    "manoeuvre_metrics": ".metrics",
})
