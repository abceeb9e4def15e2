"""Excitation for identification: a zero-impulse multisine per joint, sized on the arm itself.

Each joint gets a multisine over a band chosen from the arm's modes (:func:`excitation_band`):
from half the lowest clamped-mass frequency to 1.15 times the second-highest natural frequency
of the arm with free joints. A model with n modes per link places its highest free-joint
frequency poorly (two modes per link: 29.3 Hz for the benchmark arm, where three modes give
22.4 and 36.8 Hz) and the ones below it well (1.408, 2.199, 14.850 Hz against 1.408, 2.199,
14.849 Hz), so the band stops short of the highest. The two joints use interleaved frequency
lines, so their inputs are uncorrelated, with Schroeder phases (a low crest factor).

The arm has rigid modes (two free joints): a zero-mean torque still moves it away for good
unless its impulse *and* the integral of its impulse vanish. The torque is therefore built as
the second derivative of a windowed displacement-like signal,
``u_i = c_i d^2/dt^2 [w(t) s_i(t)]`` with ``s_i = sum_k sin(omega_k t + phi_k) / omega_k^2``
(a flat torque spectrum) and ``w`` a raised-cosine taper: the rigid arm ends where it started,
at rest. The held samples are corrected so that the sampled impulse and its moment vanish too.

The amplitudes ``c_i`` are found by simulating the (start) arm open loop: each joint's input
alone is scaled to the angle budget, then both together are shrunk until every joint stays
within ``max_angle`` (and within its declared range), each link's tip deflection within
``max_deflection`` of its length, and each torque within the arm's torque limits.

Examples
--------
>>> from flexcontrol import Arm
>>> exc = design_excitation(Arm.from_preset(), duration=4.0)
>>> exc.t.shape, exc.u.shape, bool(abs(exc.u.sum(axis=0)).max() * exc.step < 1e-9)
((4000,), (4000, 2), True)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexcontrol.checks import positive
from flexcontrol.errors import InputError

__all__ = ["Excitation", "design_excitation", "excitation_band"]

#: Fraction of the lowest clamped-mass frequency where the band starts.
BAND_LOW = 0.5
#: Multiple of the second-highest free-joint natural frequency where the band ends.
BAND_HIGH = 1.15
#: Frequency lines per joint.
LINES = 60
#: Default joint excursion budget, rad (peak, either way).
MAX_ANGLE = 0.5
#: Default tip-deflection budget: fraction of each link's length (the small-deflection range in
#: which the explicit and exact models agree to second order; the simulator's range is 0.25).
MAX_DEFLECTION = 0.03
#: Fraction of the budget used (margin for the plant differing from the start arm).
MARGIN = 0.8


@dataclass(frozen=True)
class Excitation:
    """A sampled torque profile for identification.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times, s (``t[k] = k step``); ``u[k]`` is held from ``t[k]`` to ``t[k] + step``.
    u : ndarray, shape (n, 2)
        Joint torques, N m.
    band : tuple of float
        Frequency band (low, high) of the lines, Hz.
    peaks : dict
        On the start arm, open loop: ``theta_rad`` (2,), largest joint excursions;
        ``deflection_ratio`` (2,), largest tip deflection over link length; ``torque_nm`` (2,).
    """

    t: np.ndarray
    u: np.ndarray
    band: tuple[float, float]
    peaks: dict = field(default_factory=dict)

    def __post_init__(self):
        for name in ("t", "u"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def step(self) -> float:
        """Sample interval, s."""
        return float(self.t[1] - self.t[0])

    @property
    def duration(self) -> float:
        """Duration of the profile, s (the last sample is held for one step)."""
        return float(len(self.t) * self.step)

    def to_csv(self, path: str | Path) -> None:
        """Write the profile as ``t,u1,u2`` rows (the ``csv:FILE`` term of a torque profile),
        atomically; the times are written exactly (17 digits)."""
        from flexcontrol.io import atomic_path

        with atomic_path(path) as tmp:
            np.savetxt(tmp, np.column_stack([self.t, self.u]), delimiter=",", fmt="%.17g",
                       header="t,u1,u2 (s, N m, N m): identification excitation", comments="# ")


def excitation_band(arm) -> tuple[float, float]:
    """The band (Hz) in which ``arm``'s model represents the arm (module docstring).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> [round(f, 2) for f in excitation_band(Arm.from_preset())]
    [0.24, 18.54]
    """
    from flexcontrol.linear.modal import modal_analysis

    clamped = np.concatenate([np.asarray(m.frequency_hz, dtype=float) for m in arm.modes])
    free = np.sort(np.asarray(modal_analysis(arm, [0.0]).frequencies_hz, dtype=float).ravel())
    top = free[-2] if len(free) > 1 else free[-1]
    return BAND_LOW * float(clamped.min()), BAND_HIGH * float(top)


def _lines(band, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Interleaved log-spaced lines (rad/s) for joint 1 and joint 2, on the 1/duration grid."""
    df = 1.0 / duration
    k = np.unique(np.round(np.geomspace(band[0], band[1], 4 * LINES) / df).astype(int))
    k = k[k >= 1]
    if len(k) < 8:  # four lines per joint at least
        raise InputError("duration", duration, f"is too short to resolve the band {band[0]:.3g}-{band[1]:.3g} Hz "
                                               "(needs several periods of its lowest frequency)")
    idx = np.round(np.linspace(0, len(k) - 1, min(len(k), 2 * LINES))).astype(int)
    k = np.unique(k[idx])
    return 2 * np.pi * df * k[0::2], 2 * np.pi * df * k[1::2]


def _shape(w: np.ndarray, t: np.ndarray, duration: float, taper: float) -> np.ndarray:
    """d^2/dt^2 [window * sum_k sin(w_k t + phi_k) / w_k^2], normalised to a peak of 1."""
    n = len(w)
    phi = -np.pi * np.arange(n) * (np.arange(n) + 1) / n          # Schroeder phases
    arg = np.outer(t, w) + phi
    s = np.sin(arg) @ (1 / w ** 2)
    s1 = np.cos(arg) @ (1 / w)
    s2 = -np.sin(arg).sum(axis=1)
    a = np.pi / taper                                               # raised-cosine taper at both ends
    win, d1, d2 = np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
    for edge, sign in ((t, 1.0), (duration - t, -1.0)):
        on = edge < taper
        win[on] = 0.5 * (1 - np.cos(a * edge[on]))
        d1[on] = sign * 0.5 * a * np.sin(a * edge[on])
        d2[on] = 0.5 * a * a * np.cos(a * edge[on])
    u = d2 * s + 2 * d1 * s1 + win * s2
    return u / np.max(np.abs(u))


def _zero_impulse(u: np.ndarray, t: np.ndarray, step: float, duration: float) -> np.ndarray:
    """``u`` less the least-norm windowed correction that zeroes its held impulse and moment."""
    win = np.sin(np.pi * (t + step / 2) / duration) ** 2
    basis = np.column_stack([win, win * (t - duration / 2) / duration])
    A = np.vstack([np.ones_like(t), duration - t - step / 2]) * step   # impulse, final-angle moment
    M = A @ basis
    return u - basis @ np.linalg.solve(M, A @ u)


def _peaks(arm, t, u, step) -> dict:
    from flexcontrol.identify.data import held
    from flexcontrol.sim.simulator import simulate

    tr = simulate(arm, np.zeros(arm.nq), duration=len(t) * step, torque=held(t, u), dt=step, rtol=1e-6)
    if not tr.success:
        raise InputError("excitation", tr.status, f"drives the start arm out of its model ({tr.message})")
    ratio = np.abs(arm.tip_deflections(tr.q)) / np.array(arm.lengths)
    return {"theta_rad": np.max(np.abs(tr.q[:, :2]), axis=0), "deflection_ratio": np.max(ratio, axis=0),
            "torque_nm": np.max(np.abs(u), axis=0)}


def _budget(arm, max_angle: float) -> np.ndarray:
    """Largest joint excursion (rad) per joint from rest at zero: ``max_angle`` within the ranges."""
    lim = arm.parameters.limits
    room = [min(-lo, hi) for lo, hi in (lim.theta1, lim.theta2)]
    if min(room) <= 0:
        raise InputError("limits", [lim.theta1, lim.theta2], "must contain the start angle 0 rad for the excitation")
    return np.minimum(max_angle, np.array(room))


def _ratio(pk: dict, angle: np.ndarray, max_deflection: float) -> float:
    return float(min(np.min(angle / np.maximum(pk["theta_rad"], 1e-300)),
                     max_deflection / max(float(np.max(pk["deflection_ratio"])), 1e-300)))


def design_excitation(arm, duration: float, *, step: float = 1e-3, band: tuple[float, float] | None = None,
                      max_angle: float = MAX_ANGLE, max_deflection: float = MAX_DEFLECTION) -> Excitation:
    """A two-joint multisine torque for identifying ``arm`` (see the module docstring).

    Parameters
    ----------
    arm : Arm
        The start arm (its modes set the band; its simulation sets the amplitude).
    duration : float
        Length of the profile, s (> 0; a few periods of the band's lowest frequency at least).
    step : float
        Sample interval of the held torque, s (default 1 ms, the simulator's output step).
    band : (float, float), optional
        Frequency band of the lines, Hz (default :func:`excitation_band`).
    max_angle : float
        Peak joint excursion allowed, rad (also kept within the declared joint ranges).
    max_deflection : float
        Peak tip deflection allowed, fraction of each link's length.

    Returns
    -------
    Excitation
    """
    duration, step = positive("duration", duration), positive("step", step)
    max_angle, max_deflection = positive("max_angle", max_angle), positive("max_deflection", max_deflection)
    n = int(round(duration / step))
    if n < 10 or abs(n * step - duration) > 1e-9 * duration:
        raise InputError("duration", duration, f"must be a whole number (>= 10) of steps of {step:g} s")
    band = excitation_band(arm) if band is None else tuple(float(b) for b in band)
    if len(band) != 2 or not 0 < band[0] < band[1] or not band[1] < 0.5 / step:
        raise InputError("band", band, f"must be 0 < low < high < {0.5 / step:g} Hz (the Nyquist frequency)")
    t = np.arange(n) * step
    taper = min(0.1 * duration, 2.0 / band[0])
    shapes = [_zero_impulse(_shape(w, t, duration, taper), t, step, duration) for w in _lines(band, duration)]
    angle, max_deflection = MARGIN * _budget(arm, max_angle), MARGIN * max_deflection
    tlim = arm.parameters.limits.torque
    cap = np.full(2, np.inf) if tlim is None else MARGIN * np.array(tlim)
    c = np.zeros(2)
    for i in range(2):                          # each joint alone to its budget (linear in amplitude)
        probe = min(1e-2, cap[i])
        u = np.zeros((n, 2))
        u[:, i] = probe * shapes[i]
        c[i] = min(cap[i], probe * _ratio(_peaks(arm, t, u, step), angle, max_deflection))
    for _ in range(6):                          # both together, shrunk until within every budget
        u = np.column_stack([c[0] * shapes[0], c[1] * shapes[1]])
        pk = _peaks(arm, t, u, step)
        r = _ratio(pk, angle, max_deflection)
        if r >= 1.0:
            break
        c *= 0.97 * r
    else:
        raise InputError("excitation", pk, "could not be sized within the angle and deflection budgets")
    return Excitation(t, u, (float(band[0]), float(band[1])), {k: [float(x) for x in v] for k, v in pk.items()})
