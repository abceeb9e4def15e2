"""
Margins and Bode plots of a design
==================================

The sampled loop of the default LQR, broken at each torque input of the explicit design model:
gain, phase, delay and disk margins per channel, the peaks of the sensitivity S and the
complementary sensitivity T, and the Bode and Nyquist plots of each channel.
"""

import flexcontrol as fc
from flexcontrol.viz.design_plots import plot_loops

arm = fc.Arm.from_preset()
lqr = fc.design_lqr(arm, theta_ref=(0.5, 0.5))
margins = fc.loop_margins(arm, lqr)
print(margins.status, f"- |S| peak {margins.sensitivity_peak:.2f}, |T| peak {margins.complementary_peak:.2f}")
for name, ch in margins.channels.items():
    print(f"{name}: gain margin {ch.gain_margin_upper:.1f}, phase margin {ch.phase_margin_deg:.1f} deg "
          f"at {ch.crossover_hz:.2f} Hz, delay margin {ch.delay_margin_s * 1e3:.1f} ms, "
          f"disk margin {ch.disk_margin:.2f}")

fig = plot_loops(arm, lqr, title="LQR on the explicit 2+2 model, sampled at 1 kHz")
