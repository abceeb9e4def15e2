"""
Linear MPC
==========

A linear MPC at 100 Hz with a 30-sample horizon (0.3 s) moves the joints to (0.5, 0.5) rad.
:func:`flexcontrol.mpc.build` makes it with the library's defaults: the default discrete LQR's
weights, the LQR's set-point transition as reference, the torque limits as constraints and soft
bounds on the modal deflections. It is built once on the explicit model's linearisation at the
target, solves one QP per sample, and runs on the exact plant with three modes per link.
"""

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc
from flexcontrol.mpc import build

arm = fc.Arm.from_preset()
plant = fc.plant_from_spec(arm, "exact:3")
mpc = build("lmpc", arm, target=(0.5, 0.5), horizon=30, rate=100.0, torque_limit=(2.0, 1.0))
print(type(mpc).__name__, "- formulation:", mpc.formulation)
tr = fc.simulate(plant, np.zeros(plant.nq), duration=3.0, controller=mpc, torque_limit=(2.0, 1.0))
stats = mpc.statistics()
print(f"{tr.status}: joint angles at 3 s {tr.q[-1, :2].round(4)} rad; "
      f"{len(stats.status)} QPs, {np.mean(stats.status == 'solved') * 100:.0f} % solved")

# %%
fig, axes = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True, layout="constrained")
axes[0].plot(tr.t, tr.q[:, :2])
axes[0].set_ylabel("joint angle (rad)")
axes[0].legend(["θ1", "θ2"])
axes[1].step(tr.t, tr.u, where="post")
axes[1].axhline(2.0, color="0.6", lw=0.8, ls="--")
axes[1].axhline(-2.0, color="0.6", lw=0.8, ls="--")
axes[1].set(ylabel="torque (N m)", xlabel="time (s)")
axes[1].legend(["τ1", "τ2"])
