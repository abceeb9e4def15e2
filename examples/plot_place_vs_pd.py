"""
Pole placement vs joint PD
==========================

Two designs on the explicit model move the joints to (0.5, 0.5) rad: collocated joint PD
(encoders only, default gains) and full-state pole placement (default pole rule). Both run on
the exact plant with three modes per link; the plot shows the tip's distance from its target.
"""

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc

arm = fc.Arm.from_preset()
plant = fc.plant_from_spec(arm, "exact:3")
target = (0.5, 0.5)
q_target = np.r_[target, np.zeros(plant.nq - 2)]
tip_target = plant.tip_position(q_target)

fig, ax = plt.subplots(figsize=(7, 3.5), layout="constrained")
for design in (fc.design_pd(arm, theta_ref=target), fc.design_place(arm, theta_ref=target)):
    tr = fc.simulate(plant, np.zeros(plant.nq), duration=6.0, controller=design, torque_limit=(2.0, 1.0))
    err = np.linalg.norm(tr.tip - tip_target, axis=1)
    m = fc.manoeuvre_metrics(plant, tr, fc.Manoeuvre(start=(0, 0), target=target, duration=6.0))
    settle = m["tip_settling_time_s"]
    settled = f"settles within 1 mm after {settle:.2f} s" if np.isfinite(settle) else "not within 1 mm by 6 s"
    print(f"{design.name:6s} {tr.status}: tip error at 6 s {err[-1] * 1e3:.2f} mm, {settled}")
    ax.semilogy(tr.t, err, label=design.name)
ax.axhline(1e-3, color="0.5", lw=0.8, ls="--")
ax.set(xlabel="time (s)", ylabel="tip distance from target (m)")
ax.legend()
