"""Stability margins of a design's sampled loop, per torque channel, checked by the eigenvalues.

Each channel's loop is broken at the plant input with the other channel closed, on the loop
sampled at the design rate (zero-order hold; :class:`flexcontrol.design.base.LoopModel`). The
frequency response ``L_i(e^{j w T})`` is evaluated by linear solves
on a grid refined around every lightly damped pole, and its crossings are located by root finding:

* gain margins: where ``L_i`` is real and negative the loop closed with a torque factor
  ``k = -1 / L_i`` has a pole on the unit circle. Every such candidate is checked on the
  closed-loop eigenvalues (``A - k b c``), and the nearest ones below and above 1 where stability
  actually changes are ``gain_margin_lower`` (< 1; 0 when the loop stays stable down to zero gain)
  and ``gain_margin_upper`` (> 1; inf when there is none); factors below 1e-6 count as zero;
* phase margin: at each gain crossover ``|L_i| = 1``, the distance of ``arg L_i`` from -180 deg;
  the smallest one is reported, and ``delay_margin_s`` is the smallest ``PM / w_c``;
* ``disk_margin``: :func:`control.disk_margins` (balanced, skew 0) on the same grid;
* the multivariable peaks of the input sensitivity ``S = (I + L)^-1`` and ``T = I - S``;
* ``one_sample_delay_stable``: the loop with one extra sample of delay on both torques is stable.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.design.lqr import design_lqr
>>> arm = Arm.from_preset()
>>> m = loop_margins(arm, design_lqr(arm, theta_ref=(0.5, 0.5)))
>>> sorted(m.channels), m.success
(['tau1', 'tau2'], True)
>>> bool(m.channels["tau1"].gain_margin_upper > 2)
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from flexcontrol.design.base import Design, LoopModel
from flexcontrol.errors import InputError
from flexcontrol.linear.system import check_arm

__all__ = ["ChannelMargins", "MarginsResult", "loop_margins", "frequency_grid", "closed_loop_radius",
           "delayed_loop_radius"]

_CHANNELS = ("tau1", "tau2")
#: Torque factors below this count as zero gain (a free rigid mode makes the loop marginal there).
_MIN_FACTOR = 1e-6


@dataclass(frozen=True)
class ChannelMargins:
    """Margins of one torque channel (the other loop closed).

    Attributes
    ----------
    gain_margin_lower, gain_margin_upper : float
        Torque factors at which the loop loses stability (< 1 and > 1; 0 and inf when none).
    phase_margin_deg : float
        Smallest phase rotation (lag or lead) that brings ``L`` to -1 at a gain crossover, deg,
        in [0, 180] (inf when ``|L| = 1`` nowhere).
    crossover_hz : float
        Frequency of that crossover, Hz (nan when none).
    delay_margin_s : float
        Smallest extra input delay that destabilises the loop, s (inf when none).
    disk_margin : float
        Balanced disk margin alpha (:func:`control.disk_margins`, skew 0).
    disk_gain_margin : tuple of float
        The disk's gain interval ``((1 - a/2)/(1 + a/2), (1 + a/2)/(1 - a/2))``.
    disk_phase_margin_deg : float
        The disk's phase margin, deg.
    """

    gain_margin_lower: float
    gain_margin_upper: float
    phase_margin_deg: float
    crossover_hz: float
    delay_margin_s: float
    disk_margin: float
    disk_gain_margin: tuple
    disk_phase_margin_deg: float

    def as_dict(self) -> dict:
        """The margins as a plain dict (JSON-ready)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass(frozen=True, eq=False)
class MarginsResult:
    """Margins of a design's sampled loop.

    Attributes
    ----------
    channels : dict
        ``{"tau1": ChannelMargins, "tau2": ChannelMargins}``.
    sensitivity_peak, complementary_peak : float
        Largest singular value over frequency of ``S`` and ``T`` at the plant input.
    one_sample_delay_stable : bool
        The loop stays stable with one more sample of delay on both torques.
    spectral_radius : float
        Largest |z| of the nominal sampled closed loop.
    rate : float
        Sample rate of the loop, Hz.
    success, status, message
        ``status`` is ``"success"`` or ``"unstable"`` (margins of an unstable loop are not defined).
    """

    channels: dict
    sensitivity_peak: float
    complementary_peak: float
    one_sample_delay_stable: bool
    spectral_radius: float
    rate: float
    success: bool = True
    status: str = "success"
    message: str = ""
    omega: np.ndarray | None = field(default=None, repr=False)

    def __getitem__(self, channel: str) -> ChannelMargins:
        return self.channels[channel]

    def as_dict(self) -> dict:
        """Channels and peaks as a plain dict (JSON-ready)."""
        return {**{k: v.as_dict() for k, v in self.channels.items()},
                "sensitivity_peak": self.sensitivity_peak, "complementary_peak": self.complementary_peak,
                "one_sample_delay_stable": self.one_sample_delay_stable, "status": self.status}


# ---------------------------------------------------------------------- loop algebra
def closed_loop_radius(loop: LoopModel, gains=(1.0, 1.0)) -> float:
    """Spectral radius of the sampled loop closed with torque factors ``gains``."""
    return float(np.max(np.abs(np.linalg.eigvals(loop.closed(gains)))))


def delayed_loop_radius(loop: LoopModel, samples: int = 1) -> float:
    """Spectral radius of the loop with ``samples`` extra samples of delay on both torques."""
    n, m = loop.B.shape
    d = int(samples)
    N = n + d * m
    A = np.zeros((N, N))
    A[:n, :n] = loop.A
    if d == 0:
        return closed_loop_radius(loop)
    A[:n, n + (d - 1) * m:] = -loop.B           # the plant sees the oldest stored torque
    A[n:n + m, :n] = loop.C                      # newest command enters the delay line
    for k in range(1, d):
        A[n + k * m:n + (k + 1) * m, n + (k - 1) * m:n + k * m] = np.eye(m)
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def _channel(loop: LoopModel, i: int):
    """(A_i, b, c) of channel i's loop with the other channel closed."""
    j = 1 - i
    A = loop.A - np.outer(loop.B[:, j], loop.C[j])
    return A, loop.B[:, i], loop.C[i]


class _Response:
    """Evaluation of ``c (zI - A)^-1 b`` at ``z = exp(j w T)`` by linear solves (batched)."""

    def __init__(self, A, b, c, dt):
        self.A, self.b, self.c, self.dt = A, b.astype(complex), c, dt
        self.lam = np.linalg.eigvals(A)

    def __call__(self, w):
        z = np.exp(1j * np.asarray(w, dtype=float) * self.dt)
        n = self.A.shape[0]
        M = z[:, None, None] * np.eye(n)[None] - self.A[None]
        x = np.linalg.solve(M, np.broadcast_to(self.b, (len(z), n))[..., None])[..., 0]
        return x @ self.c

    def exact(self, w: float) -> complex:
        """``L(e^{j w T})`` at one frequency, rad/s."""
        return self.at_z(np.exp(1j * float(w) * self.dt))

    def at_z(self, z: complex) -> complex:
        """``L(z)`` (inf at a pole)."""
        if np.min(np.abs(z - self.lam)) < 1e-12:
            return complex(math.inf)
        n = self.A.shape[0]
        return complex(self.c @ np.linalg.solve(z * np.eye(n) - self.A, self.b))


def frequency_grid(loop: LoopModel, *, points: int = 2000) -> np.ndarray:
    """Frequencies (rad/s) up to Nyquist, log-spaced, refined around every lightly damped pole."""
    wN = math.pi / loop.dt
    w = [np.logspace(-3, math.log10(wN), points)]
    lam = np.linalg.eigvals(loop.A)
    for l0 in lam[(np.abs(lam) > 0.9) & (np.abs(lam) != 0)]:
        w0 = abs(np.angle(l0)) / loop.dt
        if w0 > 1e-3:
            off = np.logspace(-8, -0.5, 60)
            w.append(w0 * np.concatenate([1 - off, 1 + off]))
    g = np.unique(np.concatenate(w))
    return g[(g > 0) & (g < wN * (1 - 1e-9))]


def _roots(f, w, vals):
    """Refined roots of ``f`` on the grid ``w`` where ``vals`` changes sign."""
    out = []
    s = np.sign(vals)
    for k in np.nonzero(s[:-1] * s[1:] < 0)[0]:
        try:
            out.append(brentq(f, w[k], w[k + 1], xtol=1e-12 * w[k], rtol=1e-13))
        except ValueError:
            continue
    return out


# ---------------------------------------------------------------------- per-channel margins
def _gain_margins(loop: LoopModel, i: int, resp: _Response, w, L) -> tuple[float, float]:
    cands = []
    for z_end in (resp.at_z(-1.0), resp.at_z(1.0)):      # L is real at Nyquist and at DC
        if np.isfinite(z_end) and z_end.real < 0:
            cands.append(-1.0 / z_end.real)
    for wc in _roots(lambda x: float(resp.exact(x).imag), w, L.imag):
        v = resp.exact(wc)
        if v.real < 0:
            cands.append(-1.0 / v.real)
    gains = [1.0, 1.0]

    def unstable(k):
        gains[i] = k
        return closed_loop_radius(loop, gains) > 1.0 + 1e-9    # marginal (a free rigid mode) is no boundary

    upper = math.inf
    for k in sorted(c for c in cands if c > 1.0):
        if unstable(k * (1 + 1e-6)):
            upper = k
            break
    lower = 0.0
    for k in sorted((c for c in cands if _MIN_FACTOR < c < 1.0), reverse=True):
        if unstable(k * (1 - 1e-6)):
            lower = k
            break
    return float(lower), float(upper)


def _phase_margin(resp: _Response, w, L) -> tuple[float, float, float]:
    """(phase margin deg, its crossover Hz, delay margin s) over every gain crossover.

    At a crossover of phase ``phi`` the loop reaches -1 after a rotation of ``(180 + phi) mod 360``
    deg of lag (what a delay adds) or the rest of the turn in lead; the phase margin is the
    smaller of the two, the delay margin the lag divided by the crossover frequency.
    """
    pm, fc, delay = math.inf, math.nan, math.inf
    for wc in _roots(lambda x: float(abs(resp.exact(x)) - 1.0), w, np.abs(L) - 1.0):
        lag = (180.0 + math.degrees(np.angle(resp.exact(wc)))) % 360.0
        if min(lag, 360.0 - lag) < pm:
            pm, fc = min(lag, 360.0 - lag), wc / (2 * math.pi)
        delay = min(delay, math.radians(lag) / wc)
    return pm, fc, delay


def _disk_margin(L) -> tuple[float, tuple[float, float], float]:
    """Balanced (skew 0) disk margin of a single loop from its response ``L`` over the grid:
    (margin, disk gain interval, disk phase margin deg).

    :func:`control.disk_margins`'s computation for a SISO loop (python-control 0.10:
    ``DM = 1 / |S - 1/2|`` with ``S = 1 / (1 + L)``, the gamma bounds, the gain and phase margins
    of the disk; worst case over the grid), on the response already computed for the other
    margins: the library evaluates its own response one frequency at a time (without slycot),
    which made the disk margins most of a design's margin analysis.
    ``tests/design/test_design_margins.py`` checks the two against each other.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        dm = 1.0 / np.abs(1.0 / (1.0 + L) - 0.5)
        g_min, g_max = (1 - 0.5 * dm) / (1 + 0.5 * dm), (1 + 0.5 * dm) / (1 - 0.5 * dm)
        c = (1 + g_min * g_max) / (g_min + g_max)
        dpm = np.where(np.isinf(g_max), 90.0, np.where(np.abs(c) >= 1.0, math.inf, np.degrees(np.arccos(c))))
    a = float(np.min(dm)) if len(dm) else math.inf
    lo, hi = ((1 - a / 2) / (1 + a / 2), (1 + a / 2) / (1 - a / 2)) if a < 2 else (0.0, math.inf)
    return a, (lo, hi), float(np.min(dpm)) if len(dpm) else math.inf


def _peaks(loop: LoopModel, w) -> tuple[float, float]:
    """Largest singular values over ``w`` of the input sensitivity S and of T = I - S."""
    n = loop.A.shape[0]
    z = np.exp(1j * w * loop.dt)
    X = np.linalg.solve(z[:, None, None] * np.eye(n)[None] - loop.A[None], np.broadcast_to(loop.B, (len(z),) + loop.B.shape))
    L = loop.C[None] @ X
    S = np.linalg.inv(np.eye(2)[None] + L)
    s_max = float(np.max(np.linalg.norm(S, 2, axis=(1, 2))))
    t_max = float(np.max(np.linalg.norm(np.eye(2)[None] - S, 2, axis=(1, 2))))
    return s_max, t_max


def loop_margins(arm, design, *, disk: bool = True, peaks: bool = True) -> MarginsResult:
    """Gain, phase, delay and disk margins of each torque channel, and the peaks of S and T.

    Parameters
    ----------
    arm : Arm
        The design model (checked to be the design's).
    design : Design
        Any design with a sampled loop model (:attr:`Design.loop`).
    disk : bool
        Compute the disk margins (balanced, as :func:`control.disk_margins`); without them
        the disk fields are nan.
    peaks : bool
        Compute the peaks of S and T (nan without).

    Returns
    -------
    MarginsResult
        Per channel :class:`ChannelMargins`; ``status="unstable"`` (and no margins) when the
        nominal sampled loop is not stable.
    """
    check_arm(arm)
    loop = getattr(design, "loop", None)
    if not isinstance(design, Design) or not isinstance(loop, LoopModel):
        raise InputError("design", type(design).__name__, "must be a Design with a sampled loop model")
    rho = closed_loop_radius(loop)
    rate = 1.0 / loop.dt
    if rho >= 1.0:
        return MarginsResult(channels={}, sensitivity_peak=math.inf, complementary_peak=math.inf,
                             one_sample_delay_stable=False, spectral_radius=rho, rate=rate, success=False,
                             status="unstable", message=f"nominal sampled loop unstable (max |z| = {rho:.6f})")
    w = frequency_grid(loop)
    chans = {}
    for i, name in enumerate(_CHANNELS):
        A, b, c = _channel(loop, i)
        resp = _Response(A, b, c, loop.dt)
        L = resp(w)
        lower, upper = _gain_margins(loop, i, resp, w, L)
        pm, fc, delay = _phase_margin(resp, w, L)
        dm, dgm, dpm = _disk_margin(L) if disk else (math.nan, (math.nan, math.nan), math.nan)
        chans[name] = ChannelMargins(gain_margin_lower=lower, gain_margin_upper=upper, phase_margin_deg=pm,
                                     crossover_hz=fc, delay_margin_s=delay, disk_margin=dm,
                                     disk_gain_margin=dgm, disk_phase_margin_deg=dpm)
    s_pk, t_pk = _peaks(loop, w) if peaks else (math.nan, math.nan)
    delayed = delayed_loop_radius(loop, 1) < 1.0
    return MarginsResult(channels=chans, sensitivity_peak=s_pk, complementary_peak=t_pk,
                         one_sample_delay_stable=delayed, spectral_radius=rho, rate=rate,
                         message=f"{len(w)} frequencies up to {rate / 2:g} Hz", omega=w)
