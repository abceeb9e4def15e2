"""
Frequencies about a steady rotation
===================================

When the straight arm spins about the shoulder at a constant rate ω, the centrifugal field
deflects and stiffens the links. The flexible frequencies of the motion about each steady
rotation (one colour per mode) are computed for the exact model with and without the links' axial shortening and for
the explicit model, which lacks the geometric stiffening.
"""

import matplotlib.pyplot as plt
import numpy as np

import flexcontrol as fc
from flexcontrol.linear import rotating_frequencies

omegas = np.linspace(0.0, 3.0, 16)
fig, ax = plt.subplots(figsize=(7, 3.8), layout="constrained")
for kind, style in (("exact", "-"), ("exact-no-shortening", "--"), ("explicit", ":")):
    r = rotating_frequencies(fc.Arm.from_preset(model=kind), omegas)
    for j in range(r.frequencies_hz.shape[1]):
        ax.plot(r.omega, r.frequencies_hz[:, j], style, color=f"C{j}")
    ax.plot([], [], style, color="k", label=kind)
    print(f"{kind:20s} first mode {r.frequencies_hz[0, 0]:.3f} Hz at rest, "
          f"{r.frequencies_hz[-1, 0]:.3f} Hz at {omegas[-1]:.1f} rad/s; stable at all rates: {bool(r.stable.all())}")
ax.set(xlabel="shoulder rate ω (rad/s)", ylabel="flexible frequency (Hz)", yscale="log")
ax.legend(loc="center right")
