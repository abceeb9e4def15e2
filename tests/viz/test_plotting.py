"""Tests of flexcontrol.viz.plotting (styles, the figure legend) and flexcontrol.viz.linear_plots (zero classes)."""

import numpy as np
import pytest

from flexcontrol.linear import tip_zeros
from flexcontrol.viz.linear_plots import ZERO_RTOL, classify_zeros, plot_pole_zero
from flexcontrol.viz.plotting import (PALETTE, STYLE_INDEX, STYLES, color_for, figure_legend, pyplot, style_at,
                                      style_for)

#: The controllers and plans the studies draw together (controller comparison, tip tracking, robustness).
NAMES = ("joint PD", "pole placement", "LQR", "DLQR", "LQG", "scheduled LQR", "input shaping (ZVD) + LQR",
         "two-time-scale", "reflected tip", "linear MPC", "linear MPC, no deflection bound", "NMPC-RTI",
         "computed torque + DLQR", "inversion + DLQR")


def test_styles_tell_apart_every_controller_also_in_greyscale():
    styles = [style_for(n) for n in NAMES]
    assert len({s["color"] for s in styles}) == len(NAMES)
    # greyscale: line style and marker together differ for every pair
    assert len({(s["linestyle"], s["marker"]) for s in styles}) == len(NAMES)
    assert len(set(PALETTE)) == len(PALETTE) == len(STYLES) >= 12
    assert len({m for _, _, m in STYLES}) == len(STYLES)


def test_styles_are_fixed_by_name():
    assert style_for("DLQR + inversion") == style_for("dlqr") == style_at(STYLE_INDEX["dlqr"])
    assert color_for("Linear MPC") == color_for("linear mpc") != color_for("linear MPC, no deflection bound")
    assert style_for("some new controller") == style_for("some new controller")


def test_figure_legend_is_one_outside_and_names_only_drawn_curves():
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, layout="constrained")
    ax[0].plot([0, 1], [0, 1], label="a")
    ax[0].legend()
    ax[1].plot([0, 1], [1, 0], label="a")
    ax[1].plot([0, 1], [1, 2], label="b")
    ax[1].plot([0, 1], [np.nan, np.nan], label="not drawn")
    leg = figure_legend(fig)
    assert [t.get_text() for t in leg.get_texts()] == ["a", "b"]
    assert all(a.get_legend() is None for a in fig.axes)
    fig.canvas.draw()
    box = leg.get_window_extent()
    for a in fig.axes:  # below every axes, not over them
        assert box.y1 <= a.get_window_extent().y0 + 1e-6
    with pytest.raises(ValueError, match="where"):
        figure_legend(fig, where="over")
    plt.close(fig)


def test_numerically_zero_zeros_are_not_rhp_zeros(arm):
    z = tip_zeros(arm, (0.0, 0.0))  # stretched arm: a double zero at the origin splits by round-off
    c = classify_zeros(z)
    assert c["origin"].size == 2
    scale = np.max(np.abs(z.poles))
    assert np.all(np.abs(c["origin"]) < ZERO_RTOL * scale)
    assert np.all(c["rhp"].real > 1.0)  # only the physical ones, tens of 1/s
    assert sum(v.size for v in c.values()) == np.asarray(z.zeros).size
    fig = plot_pole_zero(z)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "zeros at the origin (numerically zero)" in labels and "zeros, right half plane" in labels
    pyplot().close(fig)
