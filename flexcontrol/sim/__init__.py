"""Simulation of the nonlinear arm: torque profiles, sampled-data loops, compiled integrators, trajectories."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "simulate": ".simulator",
    "Trajectory": ".trajectory",
    "TorqueProfile": ".profiles",
    "LinearStateFeedback": ".feedback",
    "RunStatus": ".status",
    "DriverCode": ".status",
    "ControlLaw": ".protocols",
    "StatefulControlLaw": ".protocols",
    "AffineScheduledLaw": ".protocols",
    "Sensor": ".protocols",
    "SampledController": ".protocols",
    "FeedforwardController": ".protocols",
    "Plant": ".protocols",
})
