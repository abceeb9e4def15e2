"""Set-point transitions: the reference half of a two-degree-of-freedom linear design.

A regulator ``u = -K (x - x_ref)`` applied to a set-point step hits the arm with its whole
proportional gain at once: large torques, large deflections (the small-deflection model's range is
left on a very flexible arm) and strong excitation of the modes the feedback cannot damp. A
:class:`SetpointTransition` moves the joint set-point from where the arm is when the controller
starts (the first measurement after ``reset()``) to the target along a smooth rest-to-rest profile,
optionally convolved with an input shaper (:mod:`flexcontrol.design.shaping`). The regulator is
unchanged; margins and closed-loop poles are those of the feedback.

Examples
--------
>>> import numpy as np
>>> tr = SetpointTransition(duration=1.0)
>>> tr.fraction(np.array([0.0, 0.5, 1.0, 2.0])).tolist()
[0.0, 0.5, 1.0, 1.0]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexcontrol.errors import InputError

__all__ = ["SetpointTransition", "MovingReference", "SetpointFeedback", "transition_duration", "resolve_transition"]

_PROFILES = ("quintic", "step")


def _quintic(s):
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)


def _quintic_scalar(s: float) -> float:
    """:func:`_quintic` of one float, in plain floating point (the per-sample path of the controllers)."""
    s = 0.0 if s < 0.0 else 1.0 if s > 1.0 else s
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)


@dataclass(frozen=True)
class SetpointTransition:
    """A rest-to-rest set-point profile, optionally input-shaped.

    Parameters
    ----------
    duration : float
        Time of the unshaped profile, s (0 with ``profile="step"``).
    profile : {"quintic", "step"}
        Minimum-jerk quintic ``s^3 (10 - 15 s + 6 s^2)`` or a step.
    amplitudes, delays : tuple of float
        Input-shaper impulses (sum of amplitudes 1, delays in s, the first 0); default one
        impulse at 0 (no shaping). The shaped profile is ``sum_i A_i p(t - t_i)``.
    deflection_per_rad : tuple of tuple, optional
        ``d[i][j]``: peak tip deflection of link j (m) for a 1 rad move of joint i over
        ``duration`` (linear closed loop). With ``allowed_deflection`` the quintic is stretched
        for large moves: deflection scales with acceleration, so the duration becomes
        ``duration * sqrt(max_j (sum_i |delta_i| d[i][j]) / allowed_j)`` when that exceeds 1.
    allowed_deflection : tuple of float, optional
        Peak tip deflection allowed per link, m.
    delay_table : (tuple, tuple of tuple), optional
        ``(theta2_grid, delays)``: impulse delays (s) at each elbow angle (rad) of the grid, for
        shapers re-timed along the move (:mod:`flexcontrol.design.shaping`); interpolated at the
        elbow angle passed to :meth:`fraction`.
    """

    duration: float = 1.0
    profile: str = "quintic"
    amplitudes: tuple = (1.0,)
    delays: tuple = (0.0,)
    deflection_per_rad: tuple | None = None
    allowed_deflection: tuple | None = None
    delay_table: tuple | None = None

    def __post_init__(self):
        if self.profile not in _PROFILES:
            raise InputError("profile", self.profile, f"must be one of {_PROFILES}")
        d = self.duration
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d) or d < 0:
            raise InputError("duration", d, "must be a duration >= 0 in s")
        if self.profile == "quintic" and d <= 0:
            raise InputError("duration", d, "must be > 0 s for a quintic profile")
        a = tuple(float(v) for v in self.amplitudes)
        t = tuple(float(v) for v in self.delays)
        if len(a) != len(t) or not a:
            raise InputError("amplitudes", a, f"must match delays ({len(t)} values)")
        if abs(sum(a) - 1.0) > 1e-9 or any(v < 0 for v in t):
            raise InputError("amplitudes", a, "must sum to 1 with delays >= 0 s")
        object.__setattr__(self, "amplitudes", a)
        object.__setattr__(self, "delays", t)

    @property
    def total_time(self) -> float:
        """Time after which the set-point is at the target for a move within the allowance, s."""
        return (self.duration if self.profile == "quintic" else 0.0) + max(self.delays)

    def duration_for(self, delta) -> float:
        """Profile duration for the joint move ``delta`` (rad), stretched if it would deflect too much."""
        if self.profile == "step" or self.deflection_per_rad is None or self.allowed_deflection is None:
            return self.duration
        d = np.abs(np.asarray(delta, dtype=float)[:2]) @ np.asarray(self.deflection_per_rad, dtype=float)
        ratio = float(np.max(d / np.asarray(self.allowed_deflection, dtype=float)))
        return self.duration * max(1.0, math.sqrt(ratio))

    def delays_at(self, theta2: float | None) -> tuple:
        """Impulse delays (s), at elbow angle ``theta2`` (rad) when there is a delay table."""
        if self.delay_table is None or theta2 is None:
            return self.delays
        grid, rows = (np.asarray(v, dtype=float) for v in self.delay_table)
        return tuple(float(np.interp(theta2, grid, rows[:, i])) for i in range(rows.shape[1]))

    def fraction(self, tau, duration: float | None = None, theta2: float | None = None) -> np.ndarray | float:
        """Fraction of the move (0 to 1) at time ``tau`` (s) after the start (elbow ``theta2`` rad
        for a configuration-dependent shaper): a float for a float ``tau``, else an array."""
        T = self.duration if duration is None else duration
        delays = self.delays_at(theta2)
        if type(tau) is float:      # one sample (the controllers' call, thousands per second): no arrays
            if self.profile == "step":
                return float(sum(A for A, d in zip(self.amplitudes, delays) if tau - d >= 0.0))
            return float(sum(A * _quintic_scalar((tau - d) / T) for A, d in zip(self.amplitudes, delays)))
        tau = np.asarray(tau, dtype=float)
        if self.profile == "step":
            return sum(A * (tau - d >= 0.0).astype(float) for A, d in zip(self.amplitudes, delays))
        return sum(A * _quintic((tau - d) / T) for A, d in zip(self.amplitudes, delays))


def transition_duration(frequency_hz: float, *, periods: float = 2.0) -> float:
    """Rule for the move time: ``periods`` periods of the lowest flexible frequency, s.

    A quintic whose duration spans two periods of a mode leaves little energy at that mode's
    frequency (its spectrum has fallen by about two orders of magnitude there), so the move
    itself excites little vibration, whatever the feedback.

    Examples
    --------
    >>> transition_duration(2.0)
    1.0
    """
    if not (math.isfinite(frequency_hz) and frequency_hz > 0):
        raise InputError("frequency_hz", frequency_hz, "must be a frequency > 0 in Hz")
    return float(periods) / float(frequency_hz)


class MovingReference:
    """The reference state of a transition: ``x_ref`` with joints moving from the first reading.

    Call :meth:`start` with the first sample's time and joint angles (after :meth:`reset`);
    :meth:`__call__` gives the reference state at time ``t``. With no transition it is ``x_ref``.
    """

    def __init__(self, x_ref, transition: SetpointTransition | None):
        self.x_ref = np.array(x_ref, dtype=float)
        self.transition = transition
        self._start: tuple[float, np.ndarray, float | None] | None = None      # (t0, theta0, duration)
        self._elbow: float | None = None

    def reset(self) -> None:
        """Forget the start."""
        self._start = None
        self._elbow = None

    @property
    def started(self) -> bool:
        return self._start is not None

    def start(self, t: float, theta) -> None:
        """Begin the transition at time ``t`` (s) from the joint angles ``theta`` (rad)."""
        th0 = np.array(theta, dtype=float)[:2].copy()
        T = None if self.transition is None else self.transition.duration_for(self.x_ref[:2] - th0)
        self._start = (float(t), th0, T)
        self._elbow = float(th0[1])

    @property
    def duration(self) -> float | None:
        """Profile duration of the current transition, s (None before the start)."""
        return None if self._start is None else self._start[2]

    def over(self, times) -> np.ndarray:
        """The reference states at ``times`` (s, ascending), as successive calls would give them
        (vectorised unless the transition's delays depend on the elbow angle), shape (n, nx)."""
        times = np.asarray(times, dtype=float)
        R = np.array(np.broadcast_to(self.x_ref, (len(times), len(self.x_ref))))
        if self._start is None or self.transition is None:
            return R
        if self.transition.delay_table is not None:     # each sample's delays follow the last reference
            return np.array([self(float(t)) for t in times])
        t0, th0, T = self._start
        f = np.asarray(self.transition.fraction(times - t0, T, self._elbow), dtype=float)
        R[:, :2] = th0 + f[:, None] * (self.x_ref[:2] - th0)
        return R

    def __call__(self, t: float) -> np.ndarray:
        r = self.x_ref.copy()
        if self._start is not None and self.transition is not None:
            t0, th0, T = self._start
            r[:2] = th0 + (self.x_ref[:2] - th0) * float(self.transition.fraction(float(t - t0), T, self._elbow))
            self._elbow = float(r[1])
        return r


class SetpointFeedback:
    """``u = u_ff - K (x - r(t))``: state feedback on a moving joint set-point.

    ``r(t)`` is ``x_ref`` with its joint angles replaced by
    ``theta0 + (theta_ref - theta0) f(t - t0)``, where ``(t0, theta0)`` are the time and joint
    angles (``y[:2]``) of the first call after :meth:`reset`, and ``f`` the transition's fraction.
    After ``t0 + transition.total_time`` it is the plain regulator.

    Parameters
    ----------
    gain : array_like, shape (2, nx)
        Feedback gain K.
    x_ref : array_like, shape (nx,)
        Final reference state (joint targets, zero deflections and rates).
    transition : SetpointTransition
        The set-point profile.
    u_ff : array_like, shape (2,), optional
        Constant feedforward torque, N m (a design's gravity compensation at its target).
    """

    def __init__(self, gain, x_ref, transition: SetpointTransition, u_ff=None):
        self.gain = np.array(gain, dtype=float)
        self.u_ff = np.zeros(2) if u_ff is None else np.array(u_ff, dtype=float).reshape(2)
        self.x_ref = np.array(x_ref, dtype=float)
        self.transition = transition
        self.reference = MovingReference(self.x_ref, transition)

    def reset(self) -> None:
        """Forget the start (the next call starts a new transition)."""
        self.reference.reset()

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        x = np.asarray(y, dtype=float)
        if not self.reference.started:
            self.reference.start(t, x[:2])
        return self.u_ff - self.gain @ (x - self.reference(t))

    def affine_schedule(self, times, y0):
        """``(K, u0)`` with ``u_k = u0[k] - K y_k`` at the sample times ``times`` (s) of a run that
        starts from the measurement ``y0``: ``u0[k] = K r(times[k])`` (the simulator's compiled
        path; see :mod:`flexcontrol.sim.feedback`)."""
        times = np.asarray(times, dtype=float)
        ref = MovingReference(self.x_ref, self.transition)
        ref.start(float(times[0]), np.asarray(y0, dtype=float)[:2])
        tr = self.transition
        if tr is None or tr.delay_table is not None:    # elbow-dependent delays: sample by sample
            R = np.array([ref(t) for t in times.tolist()])
        else:                                           # the same profile, all samples at once
            assert ref._start is not None                   # set by start() above
            t0, th0, T = ref._start
            R = np.repeat(self.x_ref[None], len(times), axis=0)
            R[:, :2] = th0 + (self.x_ref[:2] - th0) * np.asarray(tr.fraction(times - t0, T), dtype=float)[:, None]
        return self.gain, R @ self.gain.T + self.u_ff


#: Peak link tip deflection a default transition aims for, as a fraction of the link length.
ALLOWED_DEFLECTION = 0.15


def deflection_per_rad(arm, theta, gain, rate: float, duration: float) -> np.ndarray:
    """``d[i][j]``: peak tip deflection of link j (m) when joint i's set-point moves 1 rad along a
    quintic of ``duration`` s, on the sampled linear closed loop ``u = -K (x - r)``."""
    from flexcontrol.linear.system import linearize_matrices

    lm = linearize_matrices(arm, theta, dt=1.0 / rate, outputs=("deflection",))
    K = np.asarray(gain, dtype=float)[:, :lm.A.shape[0]]
    Acl = lm.A - lm.B @ K
    if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1.0:
        return np.full((2, 2), np.nan)       # an unstable loop has no peak deflection
    n = int(round((duration + 1.0) * rate))
    frac = _quintic(np.arange(n) / rate / duration)
    d = np.zeros((2, 2))
    for i in range(2):
        x = np.zeros(lm.A.shape[0])
        Bi = lm.B @ K[:, i]
        peak = np.zeros(2)
        for k in range(n):
            x = Acl @ x + Bi * frac[k]
            peak = np.maximum(peak, np.abs(lm.C @ x))
        d[i] = peak
    return d


def resolve_transition(arm, theta, transition, *, gain=None, rate: float = 1000.0):
    """The transition of a design option: ``"auto"``, a :class:`SetpointTransition` or None.

    ``"auto"`` is a quintic over two periods of the lowest pinned flexible frequency at
    ``theta`` (:func:`transition_duration`); with the design's ``gain`` it is also calibrated
    (:func:`deflection_per_rad`) to stretch for moves that would deflect a link tip by more
    than :data:`ALLOWED_DEFLECTION` of its length.
    """
    if transition is None or isinstance(transition, SetpointTransition):
        return transition
    if transition != "auto":
        raise InputError("transition", transition, "must be 'auto', a SetpointTransition or None")
    from flexcontrol.linear.modal import modal_analysis

    f1 = float(modal_analysis(arm, [theta[1]], joints="pinned", theta1=theta[0]).frequencies_hz[0, 0])
    T = transition_duration(f1)
    if gain is None:
        return SetpointTransition(duration=T)
    d = deflection_per_rad(arm, theta, gain, rate, T)
    if not np.all(np.isfinite(d)):
        return SetpointTransition(duration=T)
    return SetpointTransition(duration=T, deflection_per_rad=tuple(map(tuple, d.tolist())),
                              allowed_deflection=tuple(ALLOWED_DEFLECTION * L for L in arm.lengths))
