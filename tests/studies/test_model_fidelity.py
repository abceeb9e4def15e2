"""The model-fidelity study (quick mode): the axial shortening removes the spurious divergence."""

import json

import numpy as np

from flexcontrol import Arm
from flexcontrol.studies.framework import RESULTS_FILE, STUDIES, run_study
from flexcontrol.studies.builtin import model_fidelity as mf


def test_quick_run(tmp_path):
    assert mf.NAME in STUDIES
    res = run_study(mf.NAME, Arm.from_preset(), tmp_path, quick=True)
    doc = json.loads((tmp_path / mf.NAME / RESULTS_FILE).read_text())
    assert res.success, res.message
    checks = next(t for t in doc["tables"] if t["id"] == "checks")
    assert all(r[1] == "yes" for r in checks["rows"])
    rows = {r[0]: r for r in next(t for t in doc["tables"] if t["id"] == "rotation")["rows"]}
    # the same frequency at rest (the models agree on the undeformed arm, to the printed digits)
    assert rows["exact"][1] == rows["exact-no-shortening"][1]
    assert rows["exact"][4] == "none" and rows["exact-no-shortening"][4] != "none"
    m = doc["metrics"]
    assert m["first_mode_6_rad_s_hz"] > m["first_mode_rest_hz"] and np.isfinite(m["divergence_rate_no_shortening_rad_s"])
    for stem in ("rotation", "spin", "pulse"):
        assert (tmp_path / mf.NAME / f"{stem}.png").is_file()
