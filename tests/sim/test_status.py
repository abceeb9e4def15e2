"""Run statuses: one enum in Python, generated into the compiled driver's C enum."""

from __future__ import annotations

import re
from importlib import resources

import numpy as np

from flexcontrol import Arm, simulate
from flexcontrol.sim.engine import STATUS
from flexcontrol.sim.status import C_MARKER, OUTCOME, DriverCode, RunStatus, c_enum, with_status_enum


def test_the_driver_source_carries_the_marker_not_its_own_codes():
    for pkg, name in (("flexcontrol.sim", "driver.c"),):
        src = resources.files(pkg).joinpath(name).read_text()
        assert src.count(C_MARKER) == 1
        assert not re.search(r"FC_OK\s*=", src)              # no hand-written copy of the codes
    text = with_status_enum(src)
    for code in DriverCode:
        assert f"FC_{code.name} = {int(code)}," in text


def test_every_driver_code_ends_in_a_run_status():
    assert set(OUTCOME) == set(DriverCode)
    assert {s for s, _ in OUTCOME.values()} <= set(RunStatus)
    assert STATUS == {int(c): (s.value, w) for c, (s, w) in OUTCOME.items()}
    assert c_enum().count("FC_") == len(DriverCode)


def test_a_compiled_run_reports_the_enum_values():
    """A run that leaves the deflection range ends with the driver's DEFLECTION code, reported as
    the run status string of the enum (what results files store)."""
    arm = Arm.from_preset()
    tr = simulate(arm, np.zeros(arm.nq), duration=2.0, torque="const:3,0", max_deflection=0.01)
    assert tr.status == RunStatus.MODEL_INVALID.value and type(tr.status) is str
