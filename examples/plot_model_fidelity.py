"""
Model fidelity: explicit, exact and finite-element arms
=======================================================

The same open-loop torque pulse drives five models of the benchmark arm, from rest with the
elbow at 1.5 rad: +0.4 N m on the shoulder for 0.3 s, then −0.4 N m for 0.3 s, then zero (the
pulse of the model-fidelity study, ``studies/model_fidelity.py``), for 1.5 s.

* ``explicit``: De Luca & Siciliano's truncated equations, two assumed modes per link (the
  design model of the controllers);
* ``exact-no-shortening:3``: the untruncated Lagrangian with three modes per link, but linear
  kinematics along each link (no axial shortening);
* ``exact:3``: the exact model with the links' axial shortening, three modes per link (the
  plant every design is judged on);
* ``fem:4`` and ``fem:8``: the finite-element arm (:mod:`flexcontrol.model.fem`,
  geometrically exact cable elements in Exudyn), 4 and 8 elements per link; ``fem:8`` is the
  reference, and its distance from ``fem:4`` measures the discretisation.

The explicit model leaves its validity region during the pulse (its inertia matrix is no longer
positive definite at about 0.6 s) and its run stops there with status ``model-invalid``; the
model without the shortening stays valid but drifts up to about 3 cm from the reference; the
exact model follows the finite-element arm within a few millimetres. The finite-element arm
needs the optional extra (``pip install 'flexcontrol[fem]'``); without it ``exact:4`` is the
reference.
"""

import time

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc

arm = fc.Arm.from_preset()
specs = ["explicit", "exact-no-shortening:3", "exact:3", "fem:4", "fem:8"]
plants = {}
for spec in specs:
    try:
        plants[spec] = arm if spec == "explicit" else fc.plant_from_spec(arm, spec)
    except ImportError:  # the finite-element arm needs exudyn
        print(f"{spec}: not available (pip install 'flexcontrol[fem]')")
if "fem:8" not in plants:
    plants["exact:4"] = fc.plant_from_spec(arm, "exact:4")
reference = "fem:8" if "fem:8" in plants else "exact:4"

runs = {}
for spec, plant in plants.items():
    q0 = np.zeros(plant.nq)
    q0[1] = 1.5  # elbow angle, rad
    started = time.perf_counter()
    runs[spec] = tr = fc.simulate(plant, q0, duration=1.5, torque="pulse:0.4,0,0.3")
    print(f"{spec:22s} {tr.status:13s} to t = {tr.t[-1]:.3f} s in {time.perf_counter() - started:4.1f} s; "
          f"tip at the end ({tr.tip[-1, 0]:.4f}, {tr.tip[-1, 1]:.4f}) m")
print("explicit:", runs["explicit"].message.split(";")[0])

# %%
# Distance of every tip from the reference's, at the same times (the sample times are the same,
# 1 ms apart; a run that stopped early is compared up to its stop).

ref = runs[reference]
distance = {}
for spec, tr in runs.items():
    if spec == reference:
        continue
    n = min(len(tr.t), len(ref.t))
    distance[spec] = (tr.t[:n], 1e3 * np.linalg.norm(tr.tip[:n] - ref.tip[:n], axis=1))  # mm
    print(f"{spec:22s} largest distance from {reference}: {distance[spec][1].max():7.2f} mm")

# %%
# Tip trajectories and their distances
# ------------------------------------
# Left: the tip's coordinates in the base frame (a cross: where a run stopped early). Right: the
# distance from the reference's tip, on a logarithmic scale.

fig, axes = plt.subplot_mosaic([["x", "d"], ["y", "d"]], figsize=(9, 4.8), layout="constrained")
for k, (spec, tr) in enumerate(runs.items()):
    style = {"color": f"C{k}", "lw": 2.5 if spec == reference else 1.2, "label": spec}
    for j, key in enumerate("xy"):
        axes[key].plot(tr.t, tr.tip[:, j], **style)
        if tr.status != "success":
            axes[key].plot(tr.t[-1], tr.tip[-1, j], "x", color=f"C{k}", ms=8)
    if spec in distance:
        t, d = distance[spec]
        axes["d"].semilogy(t, np.maximum(d, 1e-6), **style)
axes["x"].set(ylabel="tip x (m)")
axes["y"].set(xlabel="time (s)", ylabel="tip y (m)")
axes["d"].set(xlabel="time (s)", ylabel=f"tip distance from {reference} (mm)", ylim=(1e-3, None))
axes["d"].grid(True, which="both", alpha=0.3)
fig.legend(*axes["x"].get_legend_handles_labels(), loc="outside upper center", ncol=len(runs), fontsize="small")
