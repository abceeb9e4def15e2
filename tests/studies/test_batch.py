"""Several studies at once (flexcontrol.studies.batch): single studies side by side in worker
processes write what they write alone; sweeping and timed studies run on their own."""

import json

from flexcontrol import Arm
from flexcontrol.studies.batch import alone, run_studies
from flexcontrol.studies.framework import RESULTS_FILE, STUDIES, run_study


def test_single_studies_side_by_side_write_what_they_write_alone(tmp_path, quick_study):
    arm = Arm.from_preset()
    names = ["open-loop-response", "configuration-dependence"]
    seen, ran_here = [], []

    def here(name):
        ran_here.append(name)
        res = run_study(name, arm, tmp_path / "batch", quick=True)
        return res.status, res.success, res.message

    run_studies(names, arm, tmp_path / "batch", quick=True, workers=2, run_one=here,
                on_done=lambda name, status, success, message, wall: seen.append((name, status, success)))
    assert sorted(seen) == sorted((n, "success", True) for n in names) and ran_here == []
    for name in names:
        alone_dir, _ = quick_study(name)  # the study run alone, in whichever process of the session
        a, b = (json.loads((d / name / RESULTS_FILE).read_text()) for d in (tmp_path / "batch", alone_dir))
        for d in (a, b):
            d.pop("provenance", None)
            d.pop("wall_time_s", None)
        assert a == b


def test_sweeping_and_timed_studies_run_on_their_own():
    assert alone(STUDIES["robustness"]) and alone(STUDIES["identification"]) and alone(STUDIES["model-validation"])
    assert alone(STUDIES["controller-comparison"]) and alone(STUDIES["tip-tracking"])
    assert not alone(STUDIES["model-fidelity"]) and not alone(STUDIES["open-loop-response"])
    # quick variants: only the timed studies keep the machine to themselves
    assert not any(alone(STUDIES[n], quick=True) for n in ("robustness", "identification", "model-validation"))
    assert alone(STUDIES["controller-comparison"], quick=True) and alone(STUDIES["tip-tracking"], quick=True)
