"""Tip paths and inversion-based feedforward plans (stable inversion, rigid baselines, tracking).

Modules: :mod:`~flexcontrol.planning.paths` (tip paths, rigid inverse kinematics),
:mod:`~flexcontrol.planning.plan` (the plan object), :mod:`~flexcontrol.planning.linear_inversion`,
:mod:`~flexcontrol.planning.inversion` (nonlinear stable inversion; the problem in
:mod:`~flexcontrol.planning.problem`, steps in :mod:`~flexcontrol.planning.shooting`, the iteration in
:mod:`~flexcontrol.planning.solver`), :mod:`~flexcontrol.planning.min_time` (the
shortest feasible duration), :mod:`~flexcontrol.planning.baselines` (rigid computed torque, joint PD)
and :mod:`~flexcontrol.planning.tracking` (time-varying LQR around a plan, replay on other plants).
"""

from flexcontrol._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "TipPath": ".paths",
    "line": ".paths",
    "arc": ".paths",
    "sampled": ".paths",
    "FeedforwardPlan": ".plan",
    "plan_inversion": ".inversion",
    "InversionOptions": ".inversion",
    "plan_linear": ".linear_inversion",
    "zero_dynamics": ".linear_inversion",
    "computed_torque_plan": ".baselines",
    "joint_pd_plan": ".baselines",
    "shortest_duration": ".min_time",
    "MinTimeResult": ".min_time",
    "PlanTracker": ".tracking",
    "ScheduledPlanTracker": ".tracking",
    "LQGPlanTracker": ".tracking",
    "PlanLoop": ".tracking",
    "plan_lqr": ".tracking",
    "feedback_gain": ".tracking",
    "track_plan": ".tracking",
    "tracking_errors": ".tracking",
    "evaluate_plan": ".tracking",
    "replay_plan": ".tracking",
    "design_model": ".tracking",
    "PLANNERS": ".registry",
})
