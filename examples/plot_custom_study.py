"""
A study of your own: a sweep of LQR torque weights
==================================================

A *study* is a Python file that defines ``NAME``, ``TITLE`` and
``run(arm, out_dir, *, quick, progress)`` returning a
:class:`~flexcontrol.studies.StudyResult`; :func:`~flexcontrol.studies.run_study` (on the command
line ``flexcontrol study run my_study.py``) runs it through the same framework as the built-in
studies of the ``studies/`` folder: it writes the study's folder ``OUT/NAME/`` with
``results.json`` (the result, the arm's parameters and their digest) and ``timing.json``, and
every sweep through :func:`~flexcontrol.studies.run_cases` stores each finished case as its own
file, so that an interrupted sweep resumes where it stopped.

The study below scales the torque weight ``R`` of the default LQR weights
(:func:`~flexcontrol.design.default_weights`; ``R`` in 1/(N m)², the state weight ``Q`` left at
its default) and judges every design on the exact plant with three modes per link: a
rest-to-rest move of the joints from (0, 0) to (0.5, 0.5) rad in 4 s, torques saturated at
(2, 1) N m. A larger ``R`` asks for gentler torques: the elbow's peak torque falls and the tip
settles later.
"""

import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc
from flexcontrol.studies import run_study
from flexcontrol.studies.framework import load_results

# %%
# The study file
# --------------
# This is the whole study, as it would be saved in ``lqr_weights.py``. ``evaluate`` is the
# function of one case; a case is a JSON-ready dict (here the weight's scale and the arm's
# parameters), and it is also the key its result is stored under. ``quick`` selects a smaller
# sweep (``flexcontrol study run lqr_weights.py --quick``).

STUDY = '''\
"""LQR torque weight: the default LQR with its torque weight scaled, on the exact plant."""
import numpy as np

from flexcontrol.studies.framework import StudyResult, run_cases, save_table_csv

NAME = "lqr-torque-weight"
TITLE = "LQR torque weight on the exact plant"
SCALES = {True: (0.1, 1.0, 10.0), False: (0.1, 0.3, 1.0, 3.0, 10.0)}  # quick, full
TARGET, DURATION, TORQUE_LIMIT = (0.5, 0.5), 4.0, (2.0, 1.0)         # rad, s, N m


def evaluate(case):
    """One design, run on the exact plant with 3 modes per link."""
    import flexcontrol as fc
    from flexcontrol.design import default_weights

    arm = fc.Arm(fc.ArmParameters.from_dict(case["parameters"]))
    R = default_weights(arm, TARGET)[1]  # 1/(N m)^2; Q is left at its default
    lqr = fc.design_lqr(arm, theta_ref=TARGET, R=case["r_scale"] * R)
    plant = fc.plant_from_spec(arm, "exact:3")
    tr = fc.simulate(plant, np.zeros(plant.nq), duration=DURATION, controller=lqr, torque_limit=TORQUE_LIMIT)
    m = fc.manoeuvre_metrics(plant, tr, fc.Manoeuvre(start=(0, 0), target=TARGET, duration=DURATION))
    keep = ("tip_settling_time_s", "peak_torque1_nm", "peak_torque2_nm", "residual_vibration_m")
    return {"status": tr.status, **{k: float(m[k]) for k in keep}}


def run(arm, out_dir, *, quick, progress):
    cases = [{"r_scale": s, "parameters": arm.parameters.to_dict()} for s in SCALES[quick]]
    results = run_cases(cases, evaluate, out_dir=out_dir / "cases", progress=progress, label="designs")
    table = {"id": "weights", "title": "Default LQR with its torque weight R scaled, on the exact 3+3 plant",
             "columns": ["R scale", "tip settling (s)", "peak torque 1 (N m)", "peak torque 2 (N m)",
                         "residual vibration (mm)", "status"],
             "rows": [[c["r_scale"], r["tip_settling_time_s"], r["peak_torque1_nm"], r["peak_torque2_nm"],
                       1e3 * r["residual_vibration_m"], r["status"]] for c, r in zip(cases, results)]}
    settled = [row for row in table["rows"] if np.isfinite(row[1])]  # NaN: the tip did not settle
    fastest = min(settled, key=lambda row: row[1])
    return StudyResult(
        name=NAME, title=TITLE, message=f"{len(cases)} designs", tables=[table],
        summary=f"The default LQR's torque weight scaled by {SCALES[quick]}, moving the joints to {TARGET} rad.",
        data=[save_table_csv(table, out_dir / "weights.csv")],
        metrics={"fastest_r_scale": fastest[0], "fastest_tip_settling_time_s": fastest[1]},
        findings=[{"text": f"R x {fastest[0]:g} settles the tip first, after {fastest[1]:.2f} s", "refs": ["weights"]}])
'''

# %%
# Run it
# ------
# The study's cases run in this process here (``executor="serial"``, a gallery page is one
# process). From a shell, ``flexcontrol study run lqr_weights.py`` runs them on the process pool
# (``--workers N``) or on Dask (``--executor dask``): the workers import the study file by its path
# before they run its case function (on a real cluster the file must be at the same path on the
# workers).

work = tempfile.TemporaryDirectory(prefix="flexcontrol-study-")  # removed at the end
folder = Path(work.name)
(folder / "lqr_weights.py").write_text(STUDY)
arm = fc.Arm.from_preset()

started = time.perf_counter()
result = run_study(str(folder / "lqr_weights.py"), arm, folder / "results", executor="serial")
print(f"{result.name}: {result.status}, {result.message} in {time.perf_counter() - started:.1f} s")
print(result.findings[0]["text"])

# %%
# The results folder: ``results.json`` and ``timing.json`` from the framework, the study's own
# CSV table, and one file per case. A second run finds every case stored and only collects them.

for path in sorted((folder / "results").rglob("*")):
    if path.is_file():
        print(path.relative_to(folder), f"({path.stat().st_size} bytes)")

started = time.perf_counter()
again = run_study(str(folder / "lqr_weights.py"), arm, folder / "results", executor="serial")
print(f"rerun: {time.perf_counter() - started:.2f} s, same table: {again.tables == result.tables}")

# %%
# The table, read back from ``results.json``
# ------------------------------------------

stored = load_results(folder / "results", "lqr-torque-weight")
table = stored["tables"][0]
columns = table["columns"]
rows = np.array([row[:-1] for row in table["rows"]], dtype=float)  # the numeric columns
print(" | ".join(columns))
for row in table["rows"]:
    print(" | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in row))

fig, axes = plt.subplots(1, 2, figsize=(8, 3.4), layout="constrained")
axes[0].semilogx(rows[:, 0], rows[:, 1], "o-")
axes[0].set(xlabel="torque-weight scale of R", ylabel=columns[1])
for k in (2, 3):
    axes[1].semilogx(rows[:, 0], rows[:, k], "o-", label=columns[k])
axes[1].set(xlabel="torque-weight scale of R", ylabel="peak torque (N m)")
axes[1].legend()
fig.suptitle(table["title"], fontsize="medium")

work.cleanup()
