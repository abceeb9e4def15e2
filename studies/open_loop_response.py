"""Open-loop response: a bang-bang joint-torque manoeuvre and the vibration it leaves.

The arm starts at rest in its straight configuration; joint 1 gets +U1 for T then -U1 for T
(joint 2 likewise with U2), then no torque. The rigid-body impulse of the profile is zero, so a
rigid arm would stop at rest; the flexible arm is left vibrating. Reported: joint angles, tip
deflections, the tip path, the energy and the torques' work, the peak tip deflections during
the manoeuvre and the residual vibration amplitude after it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexcontrol.viz.plotting import PALETTE, figure_legend, pyplot, style_at
from flexcontrol.studies.framework import StudyResult, save_figure_pair, save_npz

NAME = "open-loop-response"
TITLE = "Open-loop bang-bang response"

#: Bang-bang torque amplitudes (N m) and the length of each half (s).
TORQUE = (0.2, 0.05)
HALF = 0.5
RTOL, ATOL = 1e-10, 1e-12
#: Final window (s) over which the end state is given as a range, (quick, full): the undamped arm keeps
#: swinging, so one sample would be arbitrary; the window spans more than one period of its slowest vibration.
END_WINDOW = (1.0, 2.0)


def manoeuvre(arm, duration: float):
    """Simulate the manoeuvre; returns the trajectory and the profile text."""
    from flexcontrol import simulate

    spec = f"pulse:{TORQUE[0]:g},{TORQUE[1]:g},{HALF:g}"
    tr = simulate(arm, np.zeros(arm.nq), duration=duration, torque=spec, rtol=RTOL, atol=ATOL)
    return tr, spec


def response_metrics(arm, tr) -> dict:
    """Peak tip deflections (during the manoeuvre), residual vibration after it, energies."""
    w = arm.tip_deflections(tr.q)
    during = tr.t <= 2 * HALF
    after = tr.t > 2 * HALF
    m = {
        "peak_tip_deflection_link1_mm": 1e3 * float(np.max(np.abs(w[:, 0]))),
        "peak_tip_deflection_link2_mm": 1e3 * float(np.max(np.abs(w[:, 1]))),
        "peak_tip_deflection_during_link2_mm": 1e3 * float(np.max(np.abs(w[during, 1]))),
        "final_theta1_rad": float(tr.q[-1, 0]),
        "final_theta2_rad": float(tr.q[-1, 1]),
        "peak_energy_J": float(np.max(tr.energy)),
    }
    if np.any(after):
        m["residual_vibration_link1_mm"] = 1e3 * float(np.max(np.abs(w[after, 0])))
        m["residual_vibration_link2_mm"] = 1e3 * float(np.max(np.abs(w[after, 1])))
        tip = tr.tip[after]
        m["residual_tip_motion_mm"] = 1e3 * float(np.max(np.linalg.norm(tip - tip.mean(axis=0), axis=1)))
        m["residual_energy_J"] = float(np.mean(tr.energy[after]))
        m["residual_joint_rate_rad_s"] = float(np.max(np.abs(tr.qd[after, :2])))
    return m



def response_figure(arm, tr, work):
    """Joint angles, tip deflections, torques and energy; colour and style name the joint or link."""
    plt = pyplot()
    fig, ax = plt.subplots(2, 2, figsize=(6.7, 3.9), layout="constrained", sharex=True)
    s1, s2 = style_at(0, markers=False), style_at(1, markers=False)
    w = arm.tip_deflections(tr.q)
    ax[0, 0].plot(tr.t, tr.q[:, 0], **s1, label=r"joint 1 / link 1 ($\theta_1$, $w_1$, $\tau_1$)")
    ax[0, 0].plot(tr.t, tr.q[:, 1], **s2, label=r"joint 2 / link 2 ($\theta_2$, $w_2$, $\tau_2$)")
    ax[0, 0].set(ylabel="joint angle (rad)")
    ax[0, 1].plot(tr.t, 1e3 * w[:, 0], **s1)
    ax[0, 1].plot(tr.t, 1e3 * w[:, 1], **s2)
    ax[0, 1].set(ylabel="tip deflection (mm)")
    ax[1, 0].step(tr.t, tr.u[:, 0], where="post", **s1)
    ax[1, 0].step(tr.t, tr.u[:, 1], where="post", **s2)
    ax[1, 0].set(xlabel="time (s)", ylabel="torque (N m)")
    ax[1, 1].plot(tr.t, 1e3 * tr.energy, **style_at(6, markers=False), label="energy E")
    ax[1, 1].plot(tr.t, 1e3 * work, **(style_at(3, markers=False) | {"linestyle": ":"}), label="work of the torques")
    ax[1, 1].set(xlabel="time (s)", ylabel="energy (mJ)")
    for a in ax.flat:
        a.axvline(2 * HALF, color="0.6", lw=0.8, ls=":")
    figure_legend(fig, ncol=2)
    return fig


def tip_path_figure(arm, tr):
    """Left: the arm at six instants of the torque profile; right: the tip path, zoomed (mm)."""
    plt = pyplot()
    fig, (ax, az) = plt.subplots(1, 2, figsize=(6.7, 2.7), layout="constrained", width_ratios=(1.3, 1.0))
    idx = np.linspace(0, np.searchsorted(tr.t, 2 * HALF), 6).astype(int)
    pts = arm.link_points(tr.q[idx])
    for k, i in enumerate(idx):
        shade = str(0.75 - 0.6 * k / (len(idx) - 1))
        for link in range(2):
            ax.plot(pts[k, link, :, 0], pts[k, link, :, 1], color=shade, lw=1.5,
                    label=f"arm at t = {tr.t[i]:.2f} s" if link == 0 else None)
    ax.plot(tr.tip[:, 0], tr.tip[:, 1], color=PALETTE[1], lw=1.0, label="tip path")
    reach = float(sum(arm.lengths))
    ax.set(xlabel="x (m)", ylabel="y (m)", aspect="equal", xlim=(-0.05 * reach, 1.05 * reach),
           ylim=(-0.3 * reach, 0.3 * reach), title="arm during the torque profile")
    ref = tr.tip[-1]
    az.plot(1e3 * (tr.tip[:, 0] - ref[0]), 1e3 * (tr.tip[:, 1] - ref[1]), color=PALETTE[1], lw=0.8)
    az.plot([0.0], [0.0], "s", color="k", mfc="none", label="tip at the end")
    az.set(xlabel="x - x(end) (mm)", ylabel="y - y(end) (mm)", title="tip path, zoomed")
    az.locator_params(nbins=5)
    figure_legend(fig, ncol=4)
    return fig


def end_swing(tr, window: float) -> dict:
    """Range of each joint angle (rad) over the last ``window`` seconds: ``{"theta1": (min, max), ...}``.

    An undamped arm keeps swinging after the torques end, so its end state is a range, not a sample.

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> t = np.linspace(0.0, 4.0, 401)
    >>> tr = SimpleNamespace(t=t, q=np.column_stack([0.1 + 0.05 * np.sin(2 * np.pi * t), 0 * t]))
    >>> [round(v, 3) for v in end_swing(tr, 1.0)["theta1"]]
    [0.05, 0.15]
    """
    last = tr.t >= tr.t[-1] - window
    return {f"theta{i + 1}": (float(np.min(tr.q[last, i])), float(np.max(tr.q[last, i]))) for i in range(2)}


def _slowest_vibration_hz(arm) -> float:
    """The lowest natural frequency of the free (pinned-joint) arm at the start, Hz."""
    from flexcontrol.linear import modal_analysis

    return float(np.min(modal_analysis(arm, [0.0], joints="pinned").frequencies_hz))


def _texts(m: dict, spec: str, swing: dict, window: float, f_slow: float) -> tuple[dict, str, list]:
    """The outcome table, the summary and the findings, all from the metrics ``m``."""
    (a1, b1), (a2, b2) = swing["theta1"], swing["theta2"]
    ranges = f"theta1 from {a1:.3f} to {b1:.3f} rad, theta2 from {a2:.3f} to {b2:.3f} rad"
    resid = "residual_vibration_link2_mm" in m
    table = {"id": "manoeuvre", "title": "The open-loop manoeuvre and its outcome", "columns": ["quantity", "value"], "rows": [
        ["torque profile", spec], ["duration (s)", m["duration_s"]], ["integrator", f"dop853, rtol {RTOL:g}"],
        ["outcome", f"{m['status']}: {m['message']}"],
        ["peak tip deflection, link 1 / link 2 (mm)", f"{m['peak_tip_deflection_link1_mm']:.3g} / {m['peak_tip_deflection_link2_mm']:.3g}"],
        [f"joint angles over the last {window:g} s (rad)", ranges],
        *([["residual vibration after the move, link 1 / link 2 (mm)",
            f"{m['residual_vibration_link1_mm']:.3g} / {m['residual_vibration_link2_mm']:.3g}"],
           ["residual energy (mJ)", f"{1e3 * m['residual_energy_J']:.3g}"]] if resid else [])],
        "note": "Residual vibration: the largest tip deflection after the torque profile ends."}
    swing_text = (f"The arm does not come to rest: over the last {window:g} s of the run "
                  f"({window * f_slow:.2g} periods of its slowest vibration, {f_slow:.3g} Hz) it swings with {ranges}")
    summary = "\n\n".join([
        f"Bang-bang torques of {TORQUE[0]:g} N m (joint 1) and {TORQUE[1]:g} N m (joint 2), {HALF:g} s each way, "
        f"would leave a rigid arm at rest. {swing_text}. "
        f"The tip of link 2 deflects by up to {m['peak_tip_deflection_link2_mm']:.3g} mm "
        f"(link 1: {m['peak_tip_deflection_link1_mm']:.3g} mm).",
        (f"With no damping and no feedback the manoeuvre leaves a residual vibration of "
         f"{m['residual_vibration_link2_mm']:.3g} mm at the tip of link 2 and {m['residual_vibration_link1_mm']:.3g} mm "
         f"at the tip of link 1 (energy {1e3 * m['residual_energy_J']:.3g} mJ): the motivation for the "
         "closed-loop designs." if resid else ""),
    ]).strip()
    findings = [{"text": swing_text, "refs": ["manoeuvre", "response"]}]
    if resid:
        findings.append({"text": f"Without feedback the bang-bang move leaves the tip of link 2 vibrating with "
                                 f"{m['residual_vibration_link2_mm']:.3g} mm amplitude after the torque ends, "
                                 f"against a peak of {m['peak_tip_deflection_link2_mm']:.3g} mm during the move",
                         "refs": ["manoeuvre", "response"]})
    return table, summary, findings


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Run the manoeuvre, write trajectory data and figures to ``out_dir``."""
    out_dir = Path(out_dir)
    duration = 3.0 if quick else 8.0
    window = END_WINDOW[0 if quick else 1]
    progress(0, 3, "simulating")
    tr, spec = manoeuvre(arm, duration)
    work = np.concatenate([[0.0], np.cumsum(np.sum(tr.u[:-1] * np.diff(tr.q[:, :2], axis=0), axis=1))])
    progress(1, 3, "metrics")
    m = response_metrics(arm, tr)
    swing = end_swing(tr, window)
    m.update(duration_s=duration, status=tr.status, message=tr.message, end_window_s=window,
             **{f"end_{k}_{e}_rad": v for k, (lo, hi) in swing.items() for e, v in (("min", lo), ("max", hi))})
    data = [save_npz(out_dir / "trajectory.npz", t=tr.t, q=tr.q, qd=tr.qd, u=tr.u, tip=tr.tip, energy=tr.energy)]
    progress(2, 3, "figures")
    figures = [*save_figure_pair(response_figure(arm, tr, work), out_dir, "response"),
               *save_figure_pair(tip_path_figure(arm, tr), out_dir, "tip_path")]
    progress(3, 3, "done")
    table, summary, findings = _texts(m, spec, swing, window, _slowest_vibration_hz(arm))
    del m["status"], m["message"]
    captions = {
        "response": f"Open-loop bang-bang response ({spec}, N m and s): joint angles, tip deflections of both links, "
                    "torques, and energy against the work of the torques (dotted vertical line: end of the torque "
                    "profile).",
        "tip_path": "Left: the arm at six instants of the torque profile (light to dark) and the tip path; right: the tip "
                    "path relative to the final tip position, in mm.",
    }
    return StudyResult(name=NAME, title=TITLE, summary=summary, figures=figures, tables=[table], metrics=m,
                       success=tr.success, status=tr.status, message=tr.message, data=data, captions=captions,
                       findings=findings)


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
