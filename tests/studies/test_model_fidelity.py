"""The model-fidelity study (quick mode): the axial shortening removes the spurious divergence, in the
arm and in the spin-up beam of Kane, Ryan & Banerjee."""

import importlib.util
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
    for stem in ("rotation", "spin", "pulse", "beam"):
        assert (tmp_path / mf.NAME / f"{stem}.png").is_file()
    # the spin-up beam: the linear model diverges (Kane, Ryan & Banerjee), the stiffened one stays bounded
    beam = {r[0].split(":")[0]: r for r in next(t for t in doc["tables"] if t["id"] == "beam")["rows"]}
    assert beam["linear"][1] == "diverged" and beam["stiffened"][1] == "success"
    assert -1.0 < float(beam["stiffened"][3]) < 0.0   # lags, by well under the 10 m length
    assert (tmp_path / mf.NAME / "beam.png").is_file()
    rest = {r[0]: r for r in next(t for t in doc["tables"] if t["id"] == "rest")["rows"]}
    if importlib.util.find_spec("exudyn") is not None:
        assert "the stiffened spin-up beam follows the finite-element beam" in {r[0] for r in checks["rows"]}
        assert beam["fem"][1] == "success" and m["beam_difference_from_fem_m"] <= m["beam_tolerance_m"]
        # the finite-element arm at rest, joints held: the exact model's frequencies (cubic elements,
        # 8 per link, resolve the first three modes to better than 1e-4)
        fem_rest = next(v for k, v in rest.items() if k.startswith("fem:"))
        assert np.allclose([float(v) for v in fem_rest[1:]], [float(v) for v in rest["exact"][1:]], rtol=1e-4)
