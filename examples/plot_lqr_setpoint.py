"""
LQR set-point move on the exact plant
=====================================

An LQR designed on the explicit model (two assumed modes per link) moves the joints from rest
at (0, 0) to (0.5, 0.5) rad; it runs on a plant that is not its design model: the exact model
with three modes per link, with the torques saturated at (2, 1) N m.
"""

import numpy as np

import flexcontrol as fc
from flexcontrol.viz import plot_trajectory

arm = fc.Arm.from_preset()
plant = fc.plant_from_spec(arm, "exact:3")
lqr = fc.design_lqr(arm, theta_ref=(0.5, 0.5))
tr = fc.simulate(plant, np.zeros(plant.nq), duration=4.0, controller=lqr, torque_limit=(2.0, 1.0))
m = fc.manoeuvre_metrics(plant, tr, fc.Manoeuvre(start=(0, 0), target=(0.5, 0.5), duration=4.0))
print(tr.status, f"- tip settles within 1 mm after {m['tip_settling_time_s']:.2f} s")

fig = plot_trajectory(plant, tr, title="LQR, explicit 2+2 design model, exact 3+3 plant")
