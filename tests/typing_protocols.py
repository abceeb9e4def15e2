"""Static conformance of the shipped controllers and plants to the declared interfaces.

Not a test module: mypy checks this file (``[tool.mypy] files`` in pyproject.toml; run by
tests/test_typing.py). Each function returns its argument as the protocol it must satisfy, so a
class that drifts from the protocol (a member renamed, a signature changed) is a type error here.
The run-time counterpart is tests/sim/test_protocols.py.
"""

from __future__ import annotations

from flexcontrol.controllers import Controller
from flexcontrol.design.base import Design, ScheduledDesign
from flexcontrol.design.composite import CompositeController
from flexcontrol.design.estimation import LQGController, MeasurementModel
from flexcontrol.design.lqr import IntegralStateFeedback
from flexcontrol.design.scheduling import ScheduledFeedback
from flexcontrol.design.setpoint import SetpointFeedback
from flexcontrol.model.arm import Arm
from flexcontrol.model.fem import FEMPlant
from flexcontrol.mpc.linear import LinearMPC
from flexcontrol.mpc.nonlinear import NonlinearMPC
from flexcontrol.planning.tracking import PlanLoop
from flexcontrol.sim.feedback import LinearStateFeedback
from flexcontrol.sim.protocols import (AffineScheduledLaw, ControlLaw, FeedforwardController, Plant,
                                       SampledController, Sensor, StatefulControlLaw)


def laws(a: LinearStateFeedback, b: SetpointFeedback, c: IntegralStateFeedback, d: LQGController,
         e: ScheduledFeedback, f: CompositeController, g: LinearMPC, h: NonlinearMPC) -> list[StatefulControlLaw]:
    return [a, b, c, d, e, f, g, h]


def scheduled(a: SetpointFeedback) -> AffineScheduledLaw:
    return a


def sensors(a: MeasurementModel) -> Sensor:
    return a


def sampled(a: Design, b: ScheduledDesign, c: LinearMPC, d: NonlinearMPC, e: Controller,
            f: PlanLoop) -> list[SampledController]:
    return [a, b, c, d, e, f]


def with_feedforward(a: Design, b: ScheduledDesign, c: PlanLoop) -> list[FeedforwardController]:
    return [a, b, c]


def law_of(a: SampledController) -> ControlLaw:
    return a.controller


def plants(a: Arm, b: FEMPlant) -> list[Plant]:
    return [a, b]
