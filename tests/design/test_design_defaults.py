"""The default designs meet the robustness rule on the benchmark arm and on arms that are not it.

Rule (issue "designs"): stable sampled loop; upper gain margins >= 2 and phase margins >= 30 deg
per channel; one extra sample of delay tolerated; every mode the joints can control damped to
zeta >= 0.05; bounded gains. The default LQR settles the tip of the exact plant within 1 mm
within 4 s of a 0.5 rad joint step.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from flexcontrol import Arm, simulate
from flexcontrol.design import design_lqg, design_lqr, design_pd, design_place, loop_margins
from flexcontrol.linear.modal import modal_controllability

TARGET = (0.5, 0.5)
#: A gain above this (N m per rad, m, rad/s or m/s) on a 1 m, sub-kilogram arm is extreme.
GAIN_BOUND = 100.0


def _variant(name):
    p = Arm.from_preset().parameters
    if name == "payload x3":
        p = dataclasses.replace(p, payload=dataclasses.replace(p.payload, mass=3 * p.payload.mass,
                                                               inertia=3 * p.payload.inertia))
    elif name == "EI x0.5":
        p = dataclasses.replace(p, link1=dataclasses.replace(p.link1, flexural_rigidity=0.5 * p.link1.flexural_rigidity),
                                link2=dataclasses.replace(p.link2, flexural_rigidity=0.5 * p.link2.flexural_rigidity))
    elif name == "3 modes":
        p = dataclasses.replace(p, link1=dataclasses.replace(p.link1, modes=3, damping=[0.0] * 3),
                                link2=dataclasses.replace(p.link2, modes=3, damping=[0.0] * 3))
    return p


ARMS = ("preset", "payload x3", "EI x0.5")
DESIGNS = {"pd": design_pd, "place": design_place, "lqr": design_lqr, "lqg": design_lqg}


class _Built(dict):
    """``built[an]`` is ``(arm, designs)``, ``designs[dn]`` the default design ``dn`` of arm ``an``,
    each made at its first use: a process (one of the test workers) makes only the designs of the
    tests it runs, each once."""

    def __init__(self, make):
        super().__init__()
        self._make = make

    def __missing__(self, key):
        self[key] = value = self._make(key)
        return value


def _arm_and_designs(an):
    arm = Arm(_variant(an))
    return arm, _Built(lambda dn: DESIGNS[dn](arm, theta_ref=TARGET))


@pytest.fixture(scope="module")
def built():
    return _Built(_arm_and_designs)


@pytest.fixture(scope="module")
def three_mode_plant():
    """The exact model with three modes per link, the plant of the designs' extra-mode checks."""
    return Arm(_variant("3 modes"), model="exact")


def _controlled_damping(arm, d):
    """Smallest damping ratio of the sampled closed-loop modes, the left-alone modes excepted."""
    mc = modal_controllability(arm, TARGET)
    s = np.log(np.asarray(d.sampled_poles, dtype=complex)) * d.rate
    keep = np.ones(len(s), bool)
    for f in mc.frequencies_hz[~mc.controllable]:
        keep &= np.abs(np.abs(s) / (2 * math.pi) - f) > 0.05 * f   # 5 %: a left-alone mode barely moves
    s = s[keep]
    return float(np.min(-s.real / np.abs(s)))


@pytest.mark.parametrize("an", ARMS)
@pytest.mark.parametrize("dn", list(DESIGNS))
def test_default_design_meets_the_robustness_rule(built, an, dn):
    arm, designs = built[an]
    d = designs[dn]
    assert d.stable, (an, dn)
    m = loop_margins(arm, d, disk=False, peaks=False)
    for ch, c in m.channels.items():
        assert c.gain_margin_upper >= 2.0, (an, dn, ch, c.gain_margin_upper)
        assert c.phase_margin_deg >= 30.0, (an, dn, ch, c.phase_margin_deg)
    assert m.one_sample_delay_stable, (an, dn)
    assert _controlled_damping(arm, d) >= 0.05, (an, dn)
    assert np.max(np.abs(d.gain)) <= GAIN_BOUND, (an, dn)


def _tip_settling(plant, tr, target, band=1e-3):
    goal = plant.tip_position(np.r_[target, np.zeros(plant.nq - 2)])
    out = np.nonzero(np.hypot(*(tr.tip - goal).T) > band)[0]
    if out.size == 0:
        return 0.0
    return math.inf if out[-1] + 1 >= len(tr.t) else float(tr.t[out[-1] + 1])


@pytest.mark.parametrize("an", ARMS)
def test_default_lqr_settles_the_exact_plant_tip(built, an):
    arm, designs = built[an]
    plant = Arm(_variant(an), model="exact")
    tr = simulate(plant, np.zeros(plant.nq), duration=6.0, controller=designs["lqr"])
    assert tr.success, tr.message
    # the acceptance: inside 1 mm within 4 s of the step (on the benchmark; the same bound
    # holds on the heavier and softer arms, whose transitions are stretched by rule)
    assert _tip_settling(plant, tr, TARGET) <= 4.0, an


def test_default_lqr_on_three_modes_per_link(three_mode_plant):
    arm = Arm(_variant("3 modes"))
    d = design_lqr(arm, theta_ref=TARGET)
    m = loop_margins(arm, d, disk=False, peaks=False)
    assert d.stable and m.one_sample_delay_stable
    assert all(c.gain_margin_upper >= 2 and c.phase_margin_deg >= 30 for c in m.channels.values())
    assert _controlled_damping(arm, d) >= 0.05
    plant = three_mode_plant
    tr = simulate(plant, np.zeros(plant.nq), duration=6.0, controller=d)
    assert tr.success and _tip_settling(plant, tr, TARGET) <= 4.0


def test_pd_left_alone_modes_are_reported(built):
    d = built["preset"][1]["pd"]
    mc = modal_controllability(built["preset"][0], TARGET)
    np.testing.assert_allclose(d.info["left_alone_hz"], mc.frequencies_hz[~mc.controllable])
    assert len(d.info["left_alone_hz"]) < len(mc.frequencies_hz)   # collocated PD controls some flexible modes


@pytest.mark.parametrize("dn", ["pd", "place", "lqr", "lqg"])
def test_default_designs_survive_one_more_mode_per_link(built, three_mode_plant, dn):
    # designed on 2 + 2 modes, run on the exact model with 3 + 3: the extra elbow mode (105 Hz,
    # tiny effective inertia) is what a too large elbow rate gain destabilises within 50 ms
    plant = three_mode_plant
    tr = simulate(plant, np.zeros(plant.nq), duration=2.0, controller=built["preset"][1][dn])
    assert tr.success, (dn, tr.message)
