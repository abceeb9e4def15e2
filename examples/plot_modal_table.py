"""
Modal table of the benchmark arm
================================

The clamped-mass modes of each link of De Luca & Siciliano's benchmark arm (the assumed modes of
the explicit model), and the natural frequencies of the whole arm over the elbow angle with the
joints free ("pinned") and locked ("clamped").
"""

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc

arm = fc.Arm.from_preset()
print(f"{'link':>4} {'mode':>4} {'f (Hz)':>10} {'beta l':>8} {'phi_e':>8} {'phi_e1 (1/m)':>13}")
for i, m in enumerate(arm.modes, start=1):
    for j in range(len(m.omega)):
        print(f"{i:4d} {j + 1:4d} {m.frequency_hz[j]:10.4f} {m.beta_l[j]:8.4f} {m.phi_e[j]:8.4f} "
              f"{m.dphi_e[j]:13.4f}")

# %%
# The arm's flexible frequencies depend on the elbow angle through the inertia matrix B(θ).
theta2 = np.linspace(0.0, np.pi / 2, 13)
fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), sharey=True, layout="constrained")
for ax, joints in zip(axes, ("pinned", "clamped")):
    r = fc.modal_analysis(arm, theta2, joints=joints)
    ax.plot(r.theta2, r.frequencies_hz, marker="o", ms=3)
    ax.set(title=f"joints {joints}", xlabel="elbow angle θ2 (rad)")
axes[0].set_ylabel("natural frequency (Hz)")
axes[0].legend([f"mode {k + 1}" for k in range(r.frequencies_hz.shape[1])], fontsize="small")
