"""Planners by name: every one takes ``(arm, path, *, dt, elbow)`` and returns a FeedforwardPlan."""

from __future__ import annotations

from flexcontrol.planning.baselines import computed_torque_plan, joint_pd_plan
from flexcontrol.planning.inversion import plan_inversion
from flexcontrol.planning.linear_inversion import plan_linear

__all__ = ["PLANNERS"]

#: Planners by name.
PLANNERS = {"inversion": plan_inversion, "linear-inversion": plan_linear,
            "rigid-computed-torque": computed_torque_plan, "joint-pd": joint_pd_plan}
