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
    tr = fc.simulate(plant, np.zeros(plant.nq), duration=4.0, controller=design, torque_limit=(2.0, 1.0))
    err = np.linalg.norm(tr.tip - tip_target, axis=1)
    m = fc.manoeuvre_metrics(plant, tr, fc.Manoeuvre(start=(0, 0), target=target, duration=4.0))
    print(f"{design.name:6s} {tr.status}: tip error at 4 s {err[-1] * 1e3:.2f} mm, "
          f"settles within 1 mm after {m['tip_settling_time_s']:.2f} s")
    ax.semilogy(tr.t, np.maximum(err, 1e-6), label=design.name)
ax.axhline(1e-3, color="0.5", lw=0.8, ls="--")
ax.set(xlabel="time (s)", ylabel="tip distance from target (m)")
ax.legend()
