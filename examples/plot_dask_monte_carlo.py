"""
A Monte Carlo sweep on a Dask cluster
=====================================

The robustness study (``studies/robustness.py``) runs every controller on plants drawn at random
(payload, flexural rigidity EI of each link, hub inertias, modal damping, 3 or 4 modes per link)
and loops drawn at random (torque-gain error, 1 ms of delay in half the runs). A case is one
controller on one drawn plant, with a few loop draws inside it, and
:func:`~flexcontrol.studies.run_cases` hands the cases to an *executor*: ``serial`` (this
process), ``local`` (a process pool, the default) or ``dask`` (a ``dask.distributed`` cluster).
Every draw comes from the case's own seed, so the numbers do not depend on which process
computed them.

Here a small slice of the sweep (joint PD and LQR, two plants each, two loop draws per plant:
8 closed-loop runs of 3 s, moving the joints from (0, 0.3) to (0.2, 0.5) rad) runs once
serially and once on a Dask cluster, and the two results are compared. The cluster is built as a
real one is: a scheduler (here the one of a ``dask.distributed.LocalCluster`` in this process,
listening on loopback only) and two worker processes started with the ``dask worker`` command,
which connect to the scheduler's address.

On a real cluster, start ``dask scheduler`` on one machine and ``dask worker
tcp://SCHEDULER:8786 --nthreads 1`` on each of the others (each with flexcontrol installed, the
same version), then give that address to the sweep:

.. code-block:: bash

   flexcontrol study run robustness --executor dask --scheduler tcp://SCHEDULER:8786

or, in Python, ``run_cases(cases, evaluate_case, out_dir=..., executor="dask",
scheduler="tcp://SCHEDULER:8786")``. Without a scheduler address the ``dask`` executor starts a
cluster of its own on this machine. Worker processes started from within a script (that cluster,
or the ``local`` executor's pool) import the script again, so such a script keeps its top-level
work under ``if __name__ == "__main__":``; the workers here are started by ``dask worker`` and
need no such guard. Without dask installed (``pip install 'flexcontrol[dask]'``) this example
runs the second sweep serially too, with a note.
"""

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc
from flexcontrol.studies import run_cases
from flexcontrol.studies.builtin import robustness

try:
    from dask.distributed import Client, LocalCluster
except ImportError:  # dask is an optional extra
    LocalCluster = None
    print("dask.distributed is not installed (pip install 'flexcontrol[dask]'): "
          "the second sweep runs on the serial executor")

arm = fc.Arm.from_preset()
# The quick variant of the study's cases, restricted to two controllers and two loop draws each.
cases = [dict(case, draws=2) for case in robustness.make_cases(arm, quick=True)
         if case["controller"] in ("pd", "lqr")]
for case in cases:
    plant = case["plant"]
    print(f"{case['label']:8s} on plant {case['plant_index']}: payload {plant['payload']['mass']:.3f} kg, "
          f"EI {plant['link1']['flexural_rigidity']:.3f} / {plant['link2']['flexural_rigidity']:.3f} N m², "
          f"{plant['link1']['modes']} modes per link")

work = tempfile.TemporaryDirectory(prefix="flexcontrol-sweep-")  # case files; removed at the end
folder = Path(work.name)

# %%
# The serial reference
# --------------------
# ``robustness.evaluate_case`` is a module-level function of an installed module, so worker
# processes can import it by name.

started = time.perf_counter()
serial = run_cases(cases, robustness.evaluate_case, out_dir=folder / "serial", executor="serial")
print(f"serial: {len(cases)} cases in {time.perf_counter() - started:.1f} s")

# %%
# The same cases on the cluster
# -----------------------------
# ``python -m distributed.cli.dask_worker`` is the ``dask worker`` command of this interpreter. The
# workers run one case at a time each (``--nthreads 1``); their log goes to a file.

started = time.perf_counter()
if LocalCluster is None:
    other = run_cases(cases, robustness.evaluate_case, out_dir=folder / "second", executor="serial")
    executor = "serial"
else:
    executor = "dask"
    with LocalCluster(n_workers=0, host="127.0.0.1", dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        with open(folder / "workers.log", "w") as log:
            workers = subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "2", "--nthreads", "1",
                 "--host", "127.0.0.1", "--no-dashboard"], stdout=log, stderr=subprocess.STDOUT)
            try:
                with Client(address) as client:
                    client.wait_for_workers(2, timeout=60)
                    print(f"scheduler {address}, workers:", ", ".join(client.scheduler_info()["workers"]))
                other = run_cases(cases, robustness.evaluate_case, out_dir=folder / "dask",
                                        executor="dask", scheduler=address)
            finally:
                workers.terminate()
                workers.wait(timeout=60)
note = " (each worker process imports flexcontrol and designs its controllers first)" if executor == "dask" else ""
print(f"{executor}: {len(cases)} cases in {time.perf_counter() - started:.1f} s{note}")
print("results identical to the serial ones:", other == serial)

# %%
# Every run, both ways
# --------------------
# The residual vibration of each run (RMS of the tip about its final mean over the last second,
# mm) from the serial sweep (bars) and from the cluster (dots), with each run's outcome (settled:
# the tip within 1 mm of its target and staying there before the end). The joint PD, which feeds
# back the joint angles and rates only, leaves tens of millimetres of vibration; the LQR less
# than one.

labels, vib_serial, vib_other = [], [], []
for case, a, b in zip(cases, serial, other):
    for k, (ra, rb) in enumerate(zip(a["runs"], b["runs"])):
        labels.append(f"{case['label']}, plant {case['plant_index']}\ndraw {k}: {ra['outcome']}")
        vib_serial.append(1e3 * ra["residual_vibration_m"])
        vib_other.append(1e3 * rb["residual_vibration_m"])
diff = np.max(np.abs(np.subtract(vib_serial, vib_other)))
print(f"largest residual-vibration difference: {diff:.3g} mm")

fig, ax = plt.subplots(figsize=(8, 3.8), layout="constrained")
x = np.arange(len(labels))
ax.bar(x, vib_serial, color="0.8", label="serial")
ax.plot(x, vib_other, "o", color="C0", label=executor)
ax.set_yscale("log")
ax.set_xticks(x, labels, fontsize="small", rotation=30, ha="right")
ax.set(ylabel="residual vibration (mm)", title=f"{len(labels)} runs; largest difference {diff:.3g} mm")
ax.legend(loc="upper right")

work.cleanup()
