"""Tip paths and inversion-based feedforward plans (stable inversion, rigid baselines)."""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "TipPath": ".paths",
    "line": ".paths",
    "arc": ".paths",
    "sampled": ".paths",
    "FeedforwardPlan": ".inversion",
    "plan_inversion": ".inversion",
    "plan_linear": ".inversion",
    "computed_torque_plan": ".inversion",
    "joint_pd_plan": ".inversion",
    "feedback_gain": ".inversion",
    "track_plan": ".inversion",
})
