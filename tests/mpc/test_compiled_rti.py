"""The real-time iteration run in-process by its generated C code (flexcontrol.mpc.compiled_rti):
the Python controller's torques on a plant that is not the design model, instances that do not
share state, and refusals of what cannot be exported."""

import dataclasses
import json

import numpy as np
import pytest

import flexcontrol as fc
from flexcontrol import Arm
from flexcontrol.errors import InputError
from flexcontrol.model.native import compiler_available
from flexcontrol.mpc.compiled_rti import CompiledRTI, compiled_rti
from flexcontrol.mpc.factory import build

pytestmark = pytest.mark.skipif(compiler_available() is None, reason="needs a C compiler")

# Both controllers run the same C for the shooting map and the same DAQP sources and flags; they
# differ only in the order of the condensing's sums (numpy's products against plain loops), about
# 1e-16 relative, which the condensed Hessian's condition number (~1e5) lifts to ~1e-11 on the QP
# solution. Over a closed loop the difference can grow with the plant's own sensitivity; 1e-9 N m
# leaves room for that, while a different active set or linearisation shows as 1e-4 N m or more.
TORQUE_BAR = 1e-9
TARGET = (0.6, -0.4)
#: Torque limits, N m: below the unconstrained move's 0.47 / 0.14 N m, so the QP's bounds bind.
LIMIT = (0.35, 0.1)


@pytest.fixture(scope="module")
def design():
    return build("nmpc-rti", Arm.from_preset(), target=TARGET, horizon=12, torque_limit=LIMIT)


@pytest.fixture(scope="module")
def plant():
    """Not the design model: the exact model, 3 modes per link, 0.05 kg more payload, 2 % damping."""
    d = Arm.from_preset().parameters.to_dict()
    d["payload"]["mass"] += 0.05
    for key in ("link1", "link2"):
        d[key]["modes"], d[key]["damping"] = 3, [0.02] * 3
    return Arm(fc.ArmParameters.from_dict(json.loads(json.dumps(d))), model="exact-no-shortening")


def _run(plant, design, law, duration=1.5):
    ctrl = dataclasses.replace(design_controller(design), controller=law)
    law.reset()
    return fc.simulate(plant, np.zeros(plant.nq), duration=duration, controller=ctrl, method="rk4", substeps=1)


def design_controller(design):
    from flexcontrol.controllers import Controller

    return Controller("nmpc-rti", design, design.rate, None, design.arm, design.torque_limit, design)


def test_compiled_torques_equal_the_python_controllers_on_another_plant(design, plant):
    law = compiled_rti(design)
    assert isinstance(law, CompiledRTI)
    py = _run(plant, design, design)
    c = _run(plant, design, law)
    assert py.status == c.status == "success"
    u = np.abs(np.asarray(py.u))
    assert np.max(u[:, 0]) == pytest.approx(LIMIT[0], abs=1e-12)      # the bounds bind: active sets matter
    assert np.max(np.abs(np.asarray(py.u) - np.asarray(c.u))) < TORQUE_BAR
    assert law.samples == round(1.5 * design.rate) and law.fallbacks == 0     # one call per sample


def test_two_instances_keep_their_own_state(design):
    a, b = compiled_rti(design), compiled_rti(design)
    xa, xb = np.zeros(12), np.zeros(12)
    xb[:2] = (0.3, 0.1)
    ua = [a(k / design.rate, xa).copy() for k in range(3)]
    a.reset()
    mixed = []
    for k in range(3):       # interleaved: b's calls must not move a's plan or warm start
        mixed.append(a(k / design.rate, xa).copy())
        b(k / design.rate, xb)
    np.testing.assert_array_equal(np.array(ua), np.array(mixed))


def test_what_cannot_be_exported_is_refused_with_its_reason():
    mpc = build("nmpc-rti", Arm.from_preset(), target=TARGET, horizon=5, torque_rate_limit=(10.0, 10.0))
    with pytest.raises(InputError, match="torque_rate"):
        compiled_rti(mpc)


def test_bad_calls_name_the_field(design):
    law = compiled_rti(design)
    with pytest.raises(InputError, match="x"):
        law(0.0, np.zeros(5))
    with pytest.raises(InputError, match="t"):
        law(float("nan"), np.zeros(12))
