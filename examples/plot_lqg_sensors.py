"""
LQG from encoders and strain gauges
===================================

An LQG controller reads what sensors on a real arm measure: the joint encoders and a strain
gauge at the root of each link (the root curvature), with noise. Its Kalman filter, designed on
the explicit model, estimates the modal deflections; on the exact plant with three modes per
link every mode contributes to the gauges (observation spillover).
"""

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc

arm = fc.Arm.from_preset()
plant = fc.plant_from_spec(arm, "exact:3")
lqg = fc.design_lqg(arm, theta_ref=(0.5, 0.5))
print("design stable:", lqg.stable, "- closed-loop states:", lqg.closed_loop.nstates)
tr = fc.simulate(plant, np.zeros(plant.nq), duration=4.0, controller=lqg, torque_limit=(2.0, 1.0))
print(tr.status, f"- joint angles at 4 s: {tr.q[-1, :2].round(4)} rad")

# %%
fig, axes = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True, layout="constrained")
axes[0].plot(tr.t, tr.q[:, :2])
axes[0].set_ylabel("joint angle (rad)")
axes[0].legend(["θ1", "θ2"])
axes[1].plot(tr.t, tr.u)
axes[1].set(ylabel="torque (N m)", xlabel="time (s)")
axes[1].legend(["τ1", "τ2"])
