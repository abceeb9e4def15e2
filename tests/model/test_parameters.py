import dataclasses
import math

import pytest

from flexcontrol import ParameterError
from flexcontrol.errors import FlexcontrolWarning
from flexcontrol.model.parameters import ArmParameters

BASE = ArmParameters.from_preset().to_toml()


def test_preset_values():
    p = ArmParameters.from_preset("deluca-siciliano-1991")
    assert p.link1.length == 0.5 and p.link2.density == 0.2
    assert p.hub2.mass == 1.0 and p.payload.inertia == 0.0005
    assert p.link2.com == 0.25 and p.link2.joint_inertia == pytest.approx(0.1 * 0.25 / 3, rel=1e-15)
    m, j = p.tip_loads(1)
    assert m == pytest.approx(1.2, rel=1e-15) and j == pytest.approx(0.1 + 1 / 120 + 0.0005 + 0.025, rel=1e-15)


def test_toml_round_trip():
    p = ArmParameters.from_preset()
    q = ArmParameters.from_toml(p.to_toml())
    assert q == p
    assert ArmParameters.from_dict(p.to_dict()) == p


def test_replace_revalidates():
    p = ArmParameters.from_preset()
    with pytest.raises(ParameterError, match="flexural_rigidity must be > 0"):
        dataclasses.replace(p.link1, flexural_rigidity=0.0)


def _edit(old, new):
    assert old in BASE
    return BASE.replace(old, new, 1)


CASES = [
    (_edit("length = 0.5", "length = -0.5"), "link1.length must be > 0"),
    (_edit("length = 0.5", "length = nan"), "link1.length must be finite"),
    (_edit("length = 0.5", "length = inf"), "link1.length must be finite"),
    (_edit("length = 0.5", 'length = "long"'), "link1.length must be a number"),
    (_edit("length = 0.5", "length = true"), "link1.length must be a number"),
    (_edit("density = 0.2", "density = 0.0"), "link1.density must be > 0"),
    (_edit("flexural_rigidity = 1.0", "flexural_rigidity = -1.0"), "link1.flexural_rigidity must be > 0"),
    (_edit("modes = 2", "modes = 0"), "link1.modes must be between 1 and 8"),
    (_edit("modes = 2", "modes = 2.5"), "link1.modes must be an integer"),
    (_edit("damping = [0.0, 0.0]", "damping = [0.0]"), "link1.damping must have one ratio per mode"),
    (_edit("damping = [0.0, 0.0]", "damping = [0.0, -0.1]"), r"link1.damping\[1\] must be >= 0"),
    (_edit("[hub2]\nmass = 1.0", "[hub2]\nmass = -1.0"), "hub2.mass must be >= 0"),
    (_edit("[payload]\nmass = 0.1", "[payload]\nmass = nan"), "payload.mass must be finite"),
    (_edit("inertia = 0.0005", "inertia = -0.0005"), "payload.inertia must be >= 0"),
    (_edit("[link1]", "[link1]\ncolour = 1"), "link1.colour is not a known key"),
    (_edit("[link1]", "[link1]\nlength = 0.4"), "is not valid TOML"),
    (BASE + "\n[extra]\nx = 1\n", "extra is not a known key"),
    (BASE.replace("[payload]\nmass = 0.1  # kg\ninertia = 0.0005  # kg m^2\n", ""), "payload is missing"),
    (_edit("[link2]\nlength = 0.5  # m\n", "[link2]\n"), "link2.length is missing"),
    (_edit("[limits]", "[limits]\ntorque = [1.0, 0.0]"), r"limits.torque\[1\] must be > 0"),
    (_edit("[limits]", "[limits]\ntheta1 = [1.0, -1.0]"), "limits.theta1 must have min < max"),
    ("this is = = not toml", "is not valid TOML"),
]


@pytest.mark.parametrize("text,message", CASES)
def test_bad_parameter_files(text, message):
    with pytest.raises(ParameterError, match=message) as exc:
        ArmParameters.from_toml(text)
    assert "\n" not in str(exc.value) and "(got " in str(exc.value)


def test_inconsistent_stated_values():
    text = BASE.replace("density = 0.2  # kg/m (or give mass = ... in kg)",
                        "density = 0.2\ncom = 0.3", 1)
    with pytest.raises(ParameterError, match="link1.com is inconsistent"):
        ArmParameters.from_toml(text)
    text = BASE.replace("density = 0.2  # kg/m (or give mass = ... in kg)", "density = 0.2\ncom = 0.6", 1)
    with pytest.raises(ParameterError, match="link1.com must lie within the link"):
        ArmParameters.from_toml(text)
    text = BASE.replace("density = 0.2  # kg/m (or give mass = ... in kg)", "mass = 0.1", 1)
    assert ArmParameters.from_toml(text).link1.density == pytest.approx(0.2, rel=1e-15)


def test_heavy_payload_warns():
    text = BASE.replace("[payload]\nmass = 0.1", "[payload]\nmass = 5.0", 1)
    with pytest.warns(FlexcontrolWarning, match="payload.mass = 5.0 kg"):
        ArmParameters.from_toml(text)


def test_unknown_preset_and_missing_file(tmp_path):
    with pytest.raises(ParameterError, match="preset is not a known preset"):
        ArmParameters.from_preset("nope")
    with pytest.raises(ParameterError, match="cannot be read"):
        ArmParameters.from_file(tmp_path / "missing.toml")


def test_digest_stable():
    a = ArmParameters.from_preset().digest()
    assert a == ArmParameters.from_preset().digest() and len(a) == 64
    assert not math.isnan(float(len(a)))
