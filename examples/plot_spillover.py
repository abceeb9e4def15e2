"""
Spillover on the check plant
============================

A design is stable on its own design model (two assumed modes per link) by construction. On
the check plant, the same arm with three more modes per link and no damping, the loop can be
unstable (spillover, Balas 1978). :func:`flexcontrol.design.onplant.on_plant` computes the
spectral radius of the sampled loop on that plant, at nominal torque gain and with either
channel scaled by 1.5; a radius above one is a growing mode.
"""

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc
from flexcontrol.design.onplant import on_plant

arm = fc.Arm.from_preset()
target = (0.5, 0.5)
designs = [fc.design_pd(arm, theta_ref=target), fc.design_place(arm, theta_ref=target),
           fc.design_lqr(arm, theta_ref=target), fc.design_lqg(arm, theta_ref=target)]
results = {d.name: on_plant(d) for d in designs}
for name, r in results.items():
    print(f"{name:6s} stable on the {r.plant_modes}+{r.plant_modes} check plant: {r.stable}; "
          f"worst pole at {r.worst_hz:.1f} Hz, growth {r.growth_1_s:+.3g} 1/s")

# %%
keys = list(next(iter(results.values())).radius)
fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
width = 0.8 / len(keys)
x = np.arange(len(results))
for k, key in enumerate(keys):
    ax.bar(x + (k - (len(keys) - 1) / 2) * width, [r.radius[key] for r in results.values()],
           width, label=f"torque gains {key}")
ax.axhline(1.0, color="k", lw=0.8)
ax.set_xticks(x, list(results))
ax.set(ylabel="spectral radius", yscale="log", title="sampled loop on the check plant (undamped)")
ax.legend(fontsize="small")
