"""
A tip-trajectory plan and its replay
====================================

Nonlinear stable inversion plans the torques that move the tip along a straight line from
(0.5, 0.5) m to (0.1, 0.6) m in 2 s, rest to rest, on the exact model. The plan is replayed on
the exact plant with three modes per link, with the time-varying LQR along the plan as feedback.
"""

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc
from flexcontrol.planning import replay_plan

arm = fc.Arm.from_preset(model="exact")  # the design model of the plan: exact, 2 modes per link
path = fc.line((0.5, 0.5), (0.1, 0.6), 2.0)
plan = fc.plan_inversion(arm, path)
print(f"plan {plan.status} in {plan.iterations} iterations: largest tip error on the model "
      f"{plan.residual * 1e6:.1f} µm, peak torque {abs(plan.u_ff).max():.2f} N m")

plant = fc.plant_from_spec(arm, "exact:3")
tr, errors = replay_plan(arm, plan, plant=plant, settle=0.5)
print(f"replay {tr.status}: tip RMS error during the move {errors['tip_rms_move'] * 1e6:.1f} µm, "
      f"largest {errors['tip_max_move'] * 1e6:.1f} µm")

# %%
fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), layout="constrained")
# the desired tip position at the replay's times (held at the end point after the plan)
desired = np.column_stack([np.interp(tr.t, plan.t, plan.tip_ref[:, k]) for k in range(2)])
axes[0].plot(tr.t, 1e6 * np.linalg.norm(tr.tip - desired, axis=1))
axes[0].set(xlabel="time (s)", ylabel="tip error on the exact 3+3 plant (µm)")
axes[1].plot(plan.t, plan.u_ff)
axes[1].set(xlabel="time (s)", ylabel="feedforward torque (N m)")
axes[1].legend(["τ1", "τ2"])
