"""
Open-loop pulse: explicit vs exact model
========================================

A bang-bang torque pulse on the shoulder (+0.2 N m for 0.5 s, then −0.2 N m for 0.5 s) excites
the links' vibration. The explicit model (De Luca & Siciliano's truncated equations) and the
exact model (the untruncated Lagrangian, with the links' axial shortening) are simulated from
rest with the same torque.
"""

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc

torque = fc.TorqueProfile.parse("pulse:0.2,0,0.5")
plants = {kind: fc.Arm.from_preset(model=kind) for kind in ("explicit", "exact")}
runs = {}
for kind, plant in plants.items():
    runs[kind] = tr = fc.simulate(plant, np.zeros(plant.nq), duration=2.0, torque=torque, dt=1e-3)
    print(f"{kind:8s} {tr.status}: θ1(2 s) = {tr.q[-1, 0]:.4f} rad, tip = {tr.tip[-1].round(4)} m")

gap = np.max(np.linalg.norm(runs["explicit"].tip - runs["exact"].tip, axis=1))
print(f"largest tip distance between the models: {gap * 1e3:.2f} mm")

# %%
fig, axes = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True, layout="constrained")
for kind, tr in runs.items():
    axes[0].plot(tr.t, tr.q[:, 0], label=kind)
    axes[1].plot(tr.t, 1e3 * plants[kind].tip_deflections(tr.q)[:, 0], label=kind)
axes[0].set_ylabel("θ1 (rad)")
axes[1].set(ylabel="link 1 tip deflection (mm)", xlabel="time (s)")
axes[0].legend()
