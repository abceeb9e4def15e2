"""Input shaping: ZV, ZVD and EI shapers on the set-point of a joint PD or LQR.

An input shaper convolves the command with a few impulses timed so that the vibration each one
starts in a mode cancels the others' (Singer & Seering, "Preshaping command inputs to reduce
system vibration", ASME J. Dyn. Sys. Meas. Control 112(1), 1990; Singhose, Seering & Singer,
"Residual vibration reduction using vector diagrams to generate shaped inputs", ASME J. Mech.
Design 116(2), 1994). Here the shaped command is the joint set-point of a feedback design
(:mod:`flexcontrol.design.setpoint`), so the modes to cancel are the closed-loop ones: those the
feedback leaves lightly damped (the left-alone modes of
:func:`~flexcontrol.linear.modal.modal_controllability` above all). Their frequencies change with
the elbow angle; with ``configuration_dependent=True`` the impulse delays are re-evaluated along
the move at the reference's current elbow angle, from a table of the closed loop (the design's
gain on the arm linearised over the elbow range).

* ZV: ``A = [1, K] / (1 + K)``, ``t = [0, Td/2]``;
* ZVD: ``A = [1, 2K, K^2] / (1 + K)^2``, ``t = [0, Td/2, Td]``;
* EI (extra insensitive, tolerable vibration V): ``A = [(1 + V)/4, (1 - V)/2, (1 + V)/4]``,
  ``t = [0, Td/2, Td]`` (the undamped form at the damped period; for light damping);

with ``K = exp(-zeta pi / sqrt(1 - zeta^2))`` and ``Td = 2 pi / (w sqrt(1 - zeta^2))``.

Examples
--------
>>> A, t = zv(1.0, 0.0)
>>> A.tolist(), t.tolist()
([0.5, 0.5], [0.0, 0.5])
>>> round(residual_vibration(*zvd(2.0, 0.05), 2.0, 0.05), 12)
0.0
"""

from __future__ import annotations

import math

import numpy as np

from flexcontrol.design.base import DEFAULT_RATE, Design
from flexcontrol.design.setpoint import SetpointFeedback, SetpointTransition
from flexcontrol.errors import InputError
from flexcontrol.linear.system import linearize_matrices

__all__ = ["zv", "zvd", "ei", "combine", "residual_vibration", "SHAPERS", "shaper_modes", "design_shaped"]


def _check(f_hz, zeta):
    if not (math.isfinite(f_hz) and f_hz > 0):
        raise InputError("f_hz", f_hz, "must be a frequency > 0 in Hz")
    if not (math.isfinite(zeta) and 0 <= zeta < 1):
        raise InputError("zeta", zeta, "must be a damping ratio in [0, 1)")
    return 2 * math.pi * f_hz * math.sqrt(1 - zeta * zeta)


def zv(f_hz: float, zeta: float = 0.0):
    """Zero-vibration shaper for a mode of ``f_hz`` Hz and damping ``zeta``: (amplitudes, delays s)."""
    wd = _check(f_hz, zeta)
    K = math.exp(-zeta * math.pi / math.sqrt(1 - zeta * zeta))
    return np.array([1.0, K]) / (1 + K), np.array([0.0, math.pi / wd])


def zvd(f_hz: float, zeta: float = 0.0):
    """Zero-vibration-and-derivative shaper (robust to frequency error): (amplitudes, delays s)."""
    wd = _check(f_hz, zeta)
    K = math.exp(-zeta * math.pi / math.sqrt(1 - zeta * zeta))
    return np.array([1.0, 2 * K, K * K]) / (1 + K) ** 2, np.array([0.0, math.pi / wd, 2 * math.pi / wd])


def ei(f_hz: float, zeta: float = 0.0, *, V: float = 0.05):
    """Extra-insensitive shaper, tolerable residual vibration ``V``: (amplitudes, delays s)."""
    wd = _check(f_hz, zeta)
    if not 0 < V < 1:
        raise InputError("V", V, "must be a tolerable vibration fraction in (0, 1)")
    return np.array([(1 + V) / 4, (1 - V) / 2, (1 + V) / 4]), np.array([0.0, math.pi / wd, 2 * math.pi / wd])


#: Shapers by name.
SHAPERS = {"zv": zv, "zvd": zvd, "ei": ei}


def combine(*shapers):
    """Convolution of shapers (one per mode): (amplitudes, delays s), sorted by delay."""
    A, t = np.array([1.0]), np.array([0.0])
    for a, d in shapers:
        A = np.outer(A, a).ravel()
        t = np.add.outer(t, d).ravel()
    order = np.argsort(t, kind="stable")
    return A[order], t[order]


def residual_vibration(amplitudes, delays, f_hz: float, zeta: float = 0.0) -> float:
    """Residual vibration of a mode after the impulses, relative to one unit impulse (0 to 1)."""
    w = 2 * math.pi * f_hz
    wd = w * math.sqrt(1 - zeta * zeta)
    A, t = np.asarray(amplitudes, dtype=float), np.asarray(delays, dtype=float)
    e = A * np.exp(zeta * w * (t - t.max()))
    return float(abs(np.sum(e * np.exp(1j * wd * t))))


def _closed_loop_modes(arm, theta, gain, rate):
    """(f Hz, zeta) of the sampled closed loop ``A - B K`` at ``theta``, ascending in frequency."""
    lm = linearize_matrices(arm, theta, dt=1.0 / rate)
    s = np.log(np.linalg.eigvals(lm.A - lm.B @ gain).astype(complex)) * rate
    s = s[s.imag > 1e-9]
    order = np.argsort(np.abs(s))
    s = s[order]
    return np.abs(s) / (2 * math.pi), -s.real / np.abs(s)


def shaper_modes(design, *, max_damping: float = 0.1, max_modes: int = 2, bandwidth: float = 0.05):
    """The closed-loop modes a shaper should cancel: damping below ``max_damping``, frequency below
    ``bandwidth`` times the rate, the ``max_modes`` slowest; list of (f Hz, zeta)."""
    f, z = _closed_loop_modes(design.arm, design.theta, design.gain[:, :2 * design.arm.nq], design.rate)
    pick = [(float(a), float(b)) for a, b in zip(f, z) if b < max_damping and a < bandwidth * design.rate]
    return pick[:max_modes]


def _delay_table(design, modes, kind, grid):
    """Delays of the combined shaper at each elbow angle of ``grid`` (modes tracked by frequency)."""
    th1 = float(design.theta[0])
    K = design.gain[:, :2 * design.arm.nq]
    rows = []
    for th2 in grid:
        f, z = _closed_loop_modes(design.arm, (th1, th2), K, design.rate)
        here = []
        for f0, _ in modes:
            k = int(np.argmin(np.abs(f - f0)))
            here.append(SHAPERS[kind](float(f[k]), float(np.clip(z[k], 0.0, 0.99))))
        rows.append(combine(*here)[1])
    return np.array(rows)


def design_shaped(arm, *, base: str = "lqr", kind: str = "zvd", theta_ref=(0.0, 0.0), profile: str = "quintic",
                  configuration_dependent: bool = True, max_modes: int = 2, rate: float = DEFAULT_RATE,
                  **base_options) -> Design:
    """A joint PD or LQR whose set-point step is input-shaped against its lightly damped modes.

    Parameters
    ----------
    arm : Arm
        The design model.
    base : {"lqr", "pd"}
        The feedback (its default design, or ``base_options``).
    kind : {"zv", "zvd", "ei"}
        The shaper, per mode; the modes' shapers are convolved.
    profile : {"quintic", "step"}
        What is shaped: the base design's default quintic transition (the move time by rule
        stays; the shaper removes what is left at the lightly damped modes), or a step (the
        classic shaped step; violent for stiff feedback on a step of this size).
    theta_ref : (float, float)
        Joint set-point, rad.
    configuration_dependent : bool
        Re-time the impulses along the move from the closed-loop modes at the reference's elbow
        angle (a table over the elbow range), instead of the modes at ``theta_ref`` only.
    max_modes : int
        How many of the slowest lightly damped closed-loop modes to shape.
    rate : float
        Controller rate, Hz.

    Returns
    -------
    Design
        The base design with a shaped step transition; ``info["shaper"]`` names the shaper and
        the modes (Hz, damping).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> d = design_shaped(Arm.from_preset(), base="pd", kind="zv", theta_ref=(0.5, 0.5))
    >>> d.name, d.info["shaper"]["kind"]
    ('pd+zv', 'zv')
    """
    from flexcontrol.design.lqr import design_lqr
    from flexcontrol.design.pd import design_pd

    if base not in ("lqr", "pd"):
        raise InputError("base", base, "must be 'lqr' or 'pd'")
    if kind not in SHAPERS:
        raise InputError("kind", kind, f"must be one of {tuple(SHAPERS)}")
    fn = design_lqr if base == "lqr" else design_pd
    if profile not in ("quintic", "step"):
        raise InputError("profile", profile, "must be 'quintic' or 'step'")
    d = fn(arm, theta_ref=theta_ref, rate=rate, **base_options)
    auto = d.controller.transition if isinstance(d.controller, SetpointFeedback) else None
    modes = shaper_modes(d, max_modes=max_modes)
    if not modes:
        raise InputError("base", base, "leaves no lightly damped mode to shape")
    A, t = combine(*(SHAPERS[kind](f, z) for f, z in modes))
    table = None
    if configuration_dependent:
        lo, hi = arm.parameters.limits.theta2
        grid = np.linspace(max(lo, -math.pi), min(hi, math.pi), 25)
        table = (tuple(grid.tolist()), tuple(map(tuple, _delay_table(d, modes, kind, grid).tolist())))
    quintic = auto if profile == "quintic" else None
    tr = SetpointTransition(duration=quintic.duration if quintic is not None else 0.0,
                            profile="quintic" if quintic is not None else "step",
                            amplitudes=tuple(A.tolist()), delays=tuple(t.tolist()), delay_table=table,
                            deflection_per_rad=quintic.deflection_per_rad if quintic is not None else None,
                            allowed_deflection=quintic.allowed_deflection if quintic is not None else None)
    info = dict(d.info, shaper={"kind": kind, "modes": modes, "configuration_dependent": configuration_dependent,
                                "profile": tr.profile},
                transition_s=tr.total_time)
    return Design(name=f"{d.name}+{kind}", controller=SetpointFeedback(d.gain, d.x_ref, tr), gain=d.gain,
                  closed_loop=d.closed_loop, poles=d.poles, sampled_poles=d.sampled_poles, theta=d.theta,
                  x_ref=d.x_ref, rate=d.rate, lqr=d.lqr, info=info, arm=arm, loop=d.loop)
