"""The planner on arms that are not the preset: every move converges within the tip tolerance and
replays on a plant with a third mode per link, or ends infeasible naming the binding limit."""

import dataclasses
import math

import pytest

from flexcontrol import Arm
from flexcontrol.model.plant import plant_from_spec
from flexcontrol.planning import line, plan_inversion
from flexcontrol.planning.tracking import replay_plan

R = dataclasses.replace
C45 = math.cos(math.pi / 4)


def arm_variant(name):
    p = Arm.from_preset().parameters
    if name == "long-soft":  # longer first link, softer second link, heavy payload
        p = R(p, link1=R(p.link1, length=0.6), link2=R(p.link2, flexural_rigidity=2.0), payload=R(p.payload, mass=0.25))
    elif name == "short-stiff":
        p = R(p, link1=R(p.link1, length=0.4, flexural_rigidity=3 * p.link1.flexural_rigidity),
              link2=R(p.link2, length=0.35, flexural_rigidity=3 * p.link2.flexural_rigidity), payload=R(p.payload, mass=0.05))
    elif name == "heavy-hub":
        p = R(p, payload=R(p.payload, mass=0.3), hub1=R(p.hub1, inertia=2 * p.hub1.inertia))
    return Arm(p, model="exact")


def move(arm, angle_deg, duration):
    """From 0.4 of the reach at 45 degrees to 0.75 (45 degrees) or 0.5 (other angles) of it."""
    r = sum(arm.lengths)
    a = math.radians(angle_deg)
    r1 = 0.75 if angle_deg == 45 else 0.5
    return line((0.4 * r * C45, 0.4 * r * C45), (r1 * r * math.cos(a), r1 * r * math.sin(a)), duration)


def check(arm, path):
    plan = plan_inversion(arm, path)
    if not plan.success:
        # an honest failure: infeasible with the binding limit named, never a silent non-convergence
        assert plan.status == "infeasible" and plan.info["binding"], plan.message
        return plan
    assert plan.residual <= 1e-4
    # the tracker's spillover check warns (StabilityWarning, an error under the test settings) if it
    # still destabilises its check plant
    tr, err = replay_plan(arm, plan, plant=plant_from_spec(arm, "exact:3"))
    # an unmodelled third mode per link: within the 1 mm RMS bar
    assert tr.success and err["tip_rms_move"] < 1e-3, tr.message
    return plan


@pytest.mark.parametrize("name", ["short-stiff", "heavy-hub"])
def test_diagonal_move_on_other_arms(name):
    arm = arm_variant(name)
    assert check(arm, move(arm, 45, 1.5)).success


@pytest.mark.slow
@pytest.mark.parametrize("name", ["long-soft", "short-stiff", "heavy-hub"])
@pytest.mark.parametrize("angle, duration", [(45, 2.0), (100, 1.5), (100, 2.0)])
def test_moves_on_other_arms(name, angle, duration):
    arm = arm_variant(name)
    check(arm, move(arm, angle, duration))
