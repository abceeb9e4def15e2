"""Former home of the linear designs; the names are re-exported from their topic modules.

New code imports from :mod:`flexcontrol.design` (or the topic modules :mod:`~flexcontrol.design.pd`,
:mod:`~flexcontrol.design.placement`, :mod:`~flexcontrol.design.lqr`,
:mod:`~flexcontrol.design.estimation`, :mod:`~flexcontrol.design.scheduling`,
:mod:`~flexcontrol.design.margins`).
"""

from flexcontrol.design.base import Design, ScheduledDesign
from flexcontrol.design.estimation import DEFAULT_NOISE, LQGController, design_lqe, design_lqg, measurement_model
from flexcontrol.design.lqr import IntegralStateFeedback, default_weights, design_lqr
from flexcontrol.design.margins import loop_margins
from flexcontrol.design.pd import design_pd
from flexcontrol.design.placement import design_place, placement_poles
from flexcontrol.design.scheduling import ScheduledFeedback, design_scheduled
from flexcontrol.sim.feedback import LinearStateFeedback

__all__ = ["Design", "ScheduledDesign", "IntegralStateFeedback", "LQGController", "ScheduledFeedback",
           "LinearStateFeedback", "default_weights", "DEFAULT_NOISE", "design_pd", "placement_poles",
           "design_place", "design_lqr", "design_lqe", "design_lqg", "design_scheduled", "measurement_model",
           "loop_margins"]
