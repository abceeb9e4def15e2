"""Tests of flexcontrol.viz.design_plots and flexcontrol.viz.linear_plots (figures are built from
the same loop the margins are computed on)."""

from __future__ import annotations

import numpy as np

from flexcontrol import Arm
from flexcontrol.design import design_lqr, loop_margins
from flexcontrol.viz.design_plots import loop_responses, plot_loops


def test_loop_plot_marks_the_reported_margins():
    arm = Arm.from_preset()
    d = design_lqr(arm, theta_ref=(0.5, 0.5))
    m = loop_margins(arm, d, disk=False, peaks=False)
    w, L, sS, sT = loop_responses(d)
    for name, Li in L.items():
        fc = m[name].crossover_hz
        # |L| interpolated at the reported crossover is 1 (grid spacing near it is < 1 %)
        k = np.searchsorted(w, 2 * np.pi * fc)
        assert abs(np.abs(Li[k]) - 1.0) < 0.05, name
    # S + T = I, so their largest singular values differ by at most 1 at every frequency
    assert np.all(np.abs(sS[:, 0] - sT[:, 0]) <= 1.0 + 1e-9)
    fig = plot_loops(arm, d)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert any(f"PM {m['tau1'].phase_margin_deg:.0f} deg" in s for s in labels)
    assert len(fig.axes) == 6
