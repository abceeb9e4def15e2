"""Configuration dependence: modes and tip transmission zeros of the linearised arm over the elbow angle.

The arm is linearised about rest at ``theta = (0, theta2)`` for ``theta2`` in [0, pi] (the dynamics
do not depend on the shoulder angle). Reported:

* natural frequencies and damping ratios with the joints pinned (zero torque), clamped (locked)
  and under a joint PD (``tau_i = -KP theta_i - KD theta_i_dot`` on both joints);
* the transmission zeros from the joint torques to the tip position (x, y), in particular the
  right-half-plane zeros that make the tip channel non-minimum-phase;
* the pole-zero map of the torque-to-tip channel at the configuration :data:`THETA_MAP`.

Checks (the study succeeds when all pass):

* the clamped frequencies equal the square roots of the generalised eigenvalues of the deflection
  block, ``K_dd v = w^2 B_dd(theta) v`` (undamped arm), to ``EIG_TOL`` (relative);
* the tip channel has right-half-plane zeros at every sampled elbow angle away from the singular
  configurations ``sin(theta2) = 0`` (arm stretched or folded).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flexcontrol.viz.linear_plots import ZERO_RTOL, classify_zeros
from flexcontrol.viz.plotting import PALETTE, STYLES, pyplot, style_at
from flexcontrol.studies.framework import StudyResult, save_figure_pair, save_npz, save_table_csv

NAME = "configuration-dependence"
TITLE = "Configuration dependence of modes and tip zeros"

#: Joint PD gains of the "pd" joint condition (N m/rad, N m s/rad), equal on both joints
#: (those of :func:`flexcontrol.design.design_pd` on joint 1).
KP, KD = 2.0, 0.3
#: Relative agreement of the clamped frequencies and the deflection-block eigenvalues.
EIG_TOL = 1e-9
#: Configurations with |sin(theta2)| below this are singular (tip Jacobian loses rank).
SINGULAR_TOL = 1e-6
#: Configuration of the pole-zero map, rad (that of the examples and near the manoeuvres' targets).
THETA_MAP = (0.0, 0.5)
#: Elbow angles of the table, rad.
TABLE_THETA2 = (0.0, math.pi / 4, math.pi / 2, 3 * math.pi / 4, math.pi)


def elbow_grid(quick: bool) -> np.ndarray:
    """Elbow angles of the sweep, rad: 7 (quick) or 61 points over [0, pi], plus the table's."""
    g = np.linspace(0.0, math.pi, 7 if quick else 61)
    g = np.sort(np.concatenate([g, TABLE_THETA2, [THETA_MAP[1]]]))
    return g[np.concatenate([[True], np.diff(g) > 1e-9])]


def _undamped(arm):
    from flexcontrol.studies.setup import undamped

    return undamped(arm)


def eigen_check(arm, grid) -> tuple[np.ndarray, np.ndarray, float]:
    """Clamped frequencies of :func:`modal_analysis` against ``eigh(K_dd, B_dd(theta))``.

    Both on the undamped arm. Returns (frequencies from modal_analysis, from the eigenproblem, Hz,
    shape (n, nq - 2)) and the maximum relative difference.
    """
    import scipy.linalg

    from flexcontrol.linear import modal_analysis

    a = _undamped(arm)
    got = modal_analysis(a, grid, joints="clamped").frequencies_hz
    K = a.stiffness_matrix[2:, 2:]
    ref = []
    for th2 in grid:
        q = np.zeros(a.nq)
        q[1] = th2
        B = a.mass_matrix(q)[2:, 2:]
        ev = scipy.linalg.eigh(K, B, eigvals_only=True)
        ref.append(np.sqrt(np.maximum(np.sort(ev), 0.0)) / (2 * math.pi))
    ref = np.array(ref)
    return got, ref, float(np.max(np.abs(got - ref) / ref))


def zero_sweep(arm, grid) -> list:
    """Tip zeros (:func:`flexcontrol.linear.system.tip_zeros`) at ``(0, theta2)`` for every grid point."""
    from flexcontrol.linear import tip_zeros

    return [tip_zeros(arm, (0.0, float(th2))) for th2 in grid]


def is_singular(theta2: float) -> bool:
    """True at the stretched and folded configurations (|sin theta2| < SINGULAR_TOL)."""
    return abs(math.sin(theta2)) < SINGULAR_TOL



def frequency_figure(pinned, clamped, pd):
    """Frequencies (pinned, clamped, joint PD) and PD damping over the elbow angle; one legend below:
    colour and marker name the mode (in increasing frequency, per panel), the line the joint condition."""
    plt = pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(6.7, 2.8), layout="constrained")
    cond = {"pinned": "-", "clamped": "--", "joint PD": "-."}

    def mode_style(j, ls):
        return style_at(j, markers=False) | {"linestyle": ls, "marker": STYLES[j][2], "ms": 2.5, "mfc": "none",
                                               "markevery": 6}

    for j in range(pinned.frequencies_hz.shape[1]):
        ax[0].plot(pinned.theta2, pinned.frequencies_hz[:, j], **mode_style(j, cond["pinned"]))
        ax[0].plot(clamped.theta2, clamped.frequencies_hz[:, j], **mode_style(j, cond["clamped"]))
    for j in range(pd.frequencies_hz.shape[1]):
        ax[1].plot(pd.theta2, pd.frequencies_hz[:, j], **mode_style(j, cond["joint PD"]))
        ax[2].plot(pd.theta2, pd.damping[:, j], **mode_style(j, cond["joint PD"]))
    n = max(pinned.frequencies_hz.shape[1], pd.frequencies_hz.shape[1])
    for j in range(n):  # legend keys only: colour and marker of mode j
        ax[0].plot([], [], **(mode_style(j, "-") | {"markevery": None}), label=f"mode {j + 1}")
    for c, ls in cond.items():
        ax[0].plot([], [], color="0.2", ls=ls, label=c)
    ax[0].set(ylabel="natural frequency (Hz)", yscale="log", title="flexible modes:\npinned and clamped joints")
    ax[1].set(ylabel="natural frequency (Hz)", yscale="log", title=f"all modes, joint PD\n(kp = {KP:g}, kd = {KD:g})")
    ax[2].set(ylabel="damping ratio (-)", title="damping ratio\nunder the joint PD")
    ax[2].set_yscale("symlog", linthresh=1e-7)
    for a in ax:
        a.set_xlabel(r"elbow angle $\theta_2$ (rad)")
        a.grid(True, alpha=0.3, which="both")
    _legend_keys_drawn(fig, ax[0], n + len(cond))
    return fig


def _legend_keys_drawn(fig, ax, ncol: int) -> None:
    """One legend below the figure from the key-only lines of ``ax`` (they draw no data)."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(ncol, 5), frameon=False)


def zeros_figure(grid, zeros):
    """Right-half-plane tip zeros (by :func:`flexcontrol.viz.linear_plots.classify_zeros`: numerically zero
    ones are not counted) and their count over the elbow angle."""
    from matplotlib.ticker import MaxNLocator, ScalarFormatter

    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(6.7, 2.5), layout="constrained")
    for th2, z in zip(grid, zeros):
        r = classify_zeros(z)["rhp"]
        if r.size:
            ax[0].plot(np.full(r.size, th2), r.real, "o", mfc="none", color=PALETTE[1], ms=3.5)
        ax[1].plot(th2, r.size, "o", color=PALETTE[1] if r.size else "0.4", ms=3.5)
    sing = [g for g in grid if is_singular(g)]
    for a in ax:
        for g in sing:
            a.axvline(g, color="0.6", lw=0.8, ls=":")
        a.set_xlabel(r"elbow angle $\theta_2$ (rad)")
        a.grid(True, alpha=0.3, which="both")
    ax[0].set(ylabel="real part of the zero (1/s)", yscale="log", title="right-half-plane tip zeros")
    for axis in (ax[0].yaxis.set_major_formatter, ax[0].yaxis.set_minor_formatter):
        axis(ScalarFormatter())  # plain numbers on a range of about one decade
    ax[1].set(ylabel="number of RHP zeros", title="count (dotted: singular configurations)")
    ax[1].yaxis.set_major_locator(MaxNLocator(integer=True))
    lo, hi = ax[1].get_ylim()
    ax[1].set_ylim(min(lo, -0.5), max(hi, 0.5) + 0.5)
    return fig


def _fmt(v) -> str:
    return ", ".join(f"{x:.4g}" for x in np.ravel(v))


def _row(grid, th2):
    return int(np.argmin(np.abs(grid - th2)))


def analyse(arm, grid) -> dict:
    """Modal analyses (pinned, clamped, PD joints), the eigenvalue check and the tip zeros over ``grid``."""
    from flexcontrol.linear import modal_analysis

    pinned = modal_analysis(arm, grid, joints="pinned")
    clamped = modal_analysis(arm, grid, joints="clamped")
    pd = modal_analysis(arm, grid, joints=("pd", KP, KD))
    got, ref, eig_err = eigen_check(arm, grid)
    zeros = zero_sweep(arm, grid)
    classes = [classify_zeros(z) for z in zeros]
    rhp_real = [np.sort(np.real(c["rhp"])) for c in classes]
    return {"grid": grid, "pinned": pinned, "clamped": clamped, "pd": pd, "ref": ref, "eig_err": eig_err,
            "zeros": zeros, "n_rhp": np.array([r.size for r in rhp_real]), "rhp_real": rhp_real,
            "n_origin": np.array([c["origin"].size for c in classes]),
            "regular": np.array([not is_singular(g) for g in grid]),
            "min_rhp": np.array([r[0] if r.size else np.nan for r in rhp_real])}


def tables(a: dict) -> tuple[dict, dict, list]:
    grid, pinned, clamped, pd = a["grid"], a["pinned"], a["clamped"], a["pd"]
    rows = []
    for th2 in TABLE_THETA2:
        i = _row(grid, th2)
        rows.append([f"{grid[i]:.4f}", _fmt(pinned.frequencies_hz[i]), _fmt(clamped.frequencies_hz[i]),
                     _fmt(pd.frequencies_hz[i]), _fmt(pd.damping[i]),
                     _fmt(a["rhp_real"][i]) if a["rhp_real"][i].size else "none"])
    table = {"id": "configurations",
             "title": "Natural frequencies, damping under the joint PD and right-half-plane tip zeros at selected "
                      "elbow angles",
             "columns": ["theta2 (rad)", "pinned f (Hz)", "clamped f (Hz)", "joint PD f (Hz)", "joint PD zeta",
                         "RHP tip zeros (1/s)"],
             "rows": rows}
    n_rhp, regular = a["n_rhp"], a["regular"]
    checks = [
        ("clamped frequencies equal the deflection-block generalised eigenvalues", a["eig_err"] < EIG_TOL,
         f"max rel. difference {a['eig_err']:.2e} < {EIG_TOL:g} over {len(grid)} configurations"),
        ("RHP tip zeros at every regular sampled configuration", bool(np.all(n_rhp[regular] > 0)),
         f"{int(np.sum(n_rhp[regular] > 0))}/{int(np.sum(regular))} regular configurations "
         f"(min count {int(np.min(n_rhp[regular])) if regular.any() else 0})"),
    ]
    check_table = {"id": "checks", "title": "Checks of the linearisation over the elbow angle",
                   "columns": ["check", "passed", "detail"], "rows": [[c, "yes" if ok else "NO", d] for c, ok, d in checks]}
    return table, check_table, checks


def _metrics(a: dict) -> dict:
    fp, fc, regular, n_rhp = a["pinned"].frequencies_hz, a["clamped"].frequencies_hz, a["regular"], a["n_rhp"]
    m = {"configurations": int(len(a["grid"])), "clamped_vs_eigenproblem_max_rel": a["eig_err"],
         "regular_configurations_with_rhp_zeros": int(np.sum(n_rhp[regular] > 0)),
         "regular_configurations": int(np.sum(regular)),
         "min_rhp_zero_count_regular": int(np.min(n_rhp[regular])) if regular.any() else 0,
         "smallest_rhp_zero_regular_1_s": float(np.nanmin(a["min_rhp"][regular])) if regular.any() else math.nan,
         "pinned_f1_min_hz": float(fp[:, 0].min()), "pinned_f1_max_hz": float(fp[:, 0].max()),
         "clamped_f1_min_hz": float(fc[:, 0].min()), "clamped_f1_max_hz": float(fc[:, 0].max()),
         "pd_min_damping": float(np.min(a["pd"].damping)),
         "pd_first_mode_min_damping": float(np.min(a["pd"].damping[:, 0])),
         "max_zeros_at_origin": int(np.max(a["n_origin"])),
         "configurations_with_zeros_at_origin": int(np.sum(a["n_origin"] > 0))}
    for k in range(fp.shape[1]):
        m[f"pinned_f{k + 1}_variation_rel"] = float((fp[:, k].max() - fp[:, k].min()) / fp[:, k].min())
        m[f"clamped_f{k + 1}_variation_rel"] = float((fc[:, k].max() - fc[:, k].min()) / fc[:, k].min())
    return m


def _text(a: dict, m: dict, zm) -> tuple[str, list]:
    fc, fp = a["clamped"].frequencies_hz, a["pinned"].frequencies_hz
    pdz = a["pd"].damping
    summary = "\n\n".join([
        f"The arm was linearised about rest at {len(a['grid'])} elbow angles in [0, π] rad. With the joints "
        f"clamped the first flexible frequency ranges from {fc[:, 0].min():.4g} to {fc[:, 0].max():.4g} Hz; "
        f"with the joints pinned (free) from {fp[:, 0].min():.4g} to {fp[:, 0].max():.4g} Hz. The clamped "
        f"frequencies equal the square roots of the generalised eigenvalues of the deflection block "
        f"(K_dd, B_dd(theta)) to {a['eig_err']:.1e} (relative).",
        f"Under the collocated joint PD (kp = {KP:g} N m/rad, kd = {KD:g} N m s/rad on both joints) the lowest "
        f"closed-loop mode keeps a damping ratio of at least {pdz[:, 0].min():.2g} over the sweep, while the least "
        f"damped mode has {pdz.min():.2g}: joint feedback damps the modes that move the joints, and barely the "
        "higher modes whose shapes leave the joints almost still.",
        f"The torque-to-tip channel has {m['min_rhp_zero_count_regular']} or more right-half-plane zeros at every "
        f"regular configuration ({m['regular_configurations_with_rhp_zeros']} of {m['regular_configurations']}); "
        f"at theta = ({THETA_MAP[0]:g}, {THETA_MAP[1]:g}) rad they lie at {_fmt(zm)} 1/s. The tip is a "
        "non-minimum-phase output: high-gain tip feedback is not possible, which is why the controllers "
        "act on the joints and damp the deflections through the state."
        + (f" At {m['configurations_with_zeros_at_origin']} configuration(s) up to {m['max_zeros_at_origin']} zeros "
           f"are numerically zero (|z| at most {ZERO_RTOL:g} times the largest pole magnitude: round-off of a double zero "
           "at the origin, where the tip Jacobian loses rank) and are not counted as right-half-plane zeros."
           if m["max_zeros_at_origin"] else ""),
    ])
    f1 = m["clamped_f1_variation_rel"]
    findings = [
        {"text": f"The first clamped flexible frequency varies by {100 * f1:.3g} % over the elbow angle "
                 f"({fc[:, 0].min():.4g} to {fc[:, 0].max():.4g} Hz), so a design at one configuration meets "
                 "shifted modes elsewhere", "refs": ["configurations", "frequencies"]},
        {"text": f"The torque-to-tip transfer has right-half-plane zeros at all {m['regular_configurations']} "
                 f"regular configurations (smallest {m['smallest_rhp_zero_regular_1_s']:.3g} 1/s): tip feedback "
                 "cannot be high-gain", "refs": ["rhp_zeros", "checks"], "headline": True},
        {"text": f"Collocated joint PD damps the lowest closed-loop mode to zeta >= {pdz[:, 0].min():.2g} at every "
                 f"configuration; its least damped mode has zeta {pdz.min():.2g}", "refs": ["configurations"]},
    ]
    return summary, findings


def run(arm, out_dir: Path, *, quick: bool, progress) -> StudyResult:
    """Run the sweep (see the module docstring) and write its files to ``out_dir``."""
    from flexcontrol.linear import tip_zeros
    from flexcontrol.viz.linear_plots import plot_pole_zero

    out_dir = Path(out_dir)
    progress(0, 3, "modal analysis and zeros")
    a = analyse(arm, elbow_grid(quick))
    zmap = tip_zeros(arm, THETA_MAP)
    progress(1, 3, "figures")
    figures = [*save_figure_pair(frequency_figure(a["pinned"], a["clamped"], a["pd"]), out_dir, "frequencies"),
               *save_figure_pair(zeros_figure(a["grid"], a["zeros"]), out_dir, "rhp_zeros"),
               *save_figure_pair(plot_pole_zero(zmap, title=rf"$\theta$ = ({THETA_MAP[0]:g}, {THETA_MAP[1]:g}) rad"),
                                 out_dir, "pole_zero")]
    captions = {
        "frequencies": "Natural frequencies of the linearised arm over the elbow angle: joints pinned, clamped "
                       f"and under the joint PD (kp = {KP:g} N m/rad, kd = {KD:g} N m s/rad).",
        "rhp_zeros": "Right-half-plane zeros of the joint-torque-to-tip-position transfer over the elbow angle, and "
                     f"their number; zeros within {ZERO_RTOL:g} times the largest pole magnitude of the origin or of "
                     "the imaginary axis are numerically zero or on the axis, not counted as right-half-plane zeros.",
        "pole_zero": f"Poles and zeros of the torque-to-tip transfer at theta = ({THETA_MAP[0]:g}, {THETA_MAP[1]:g}) rad.",
    }
    progress(2, 3, "tables")
    table, check_table, checks = tables(a)
    g = a["grid"]
    data = [save_table_csv(table, out_dir / "configurations.csv"),
            save_npz(out_dir / "sweep.npz", theta2=g, pinned_hz=a["pinned"].frequencies_hz,
                     clamped_hz=a["clamped"].frequencies_hz, clamped_eig_hz=a["ref"], pd_hz=a["pd"].frequencies_hz,
                     pd_damping=a["pd"].damping, pinned_damping=a["pinned"].damping,
                     clamped_damping=a["clamped"].damping, rhp_count=a["n_rhp"], min_rhp_zero=a["min_rhp"])]
    progress(3, 3, "done")
    metrics = _metrics(a)
    summary, findings = _text(a, metrics, np.sort(np.real(classify_zeros(zmap)["rhp"])))
    failed = [c for c, ok, _ in checks if not ok]
    return StudyResult(
        name=NAME, title=TITLE, summary=summary, figures=figures, tables=[table, check_table], metrics=metrics,
        success=not failed, status="success" if not failed else "check-failed",
        message="all checks passed" if not failed else "failed: " + "; ".join(failed), data=data,
        captions=captions, findings=findings)


if __name__ == "__main__":
    import sys

    from flexcontrol.studies.framework import main

    sys.exit(main(NAME))
