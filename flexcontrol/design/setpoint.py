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
    """

    duration: float = 1.0
    profile: str = "quintic"
    amplitudes: tuple = (1.0,)
    delays: tuple = (0.0,)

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
        """Time after which the set-point is at the target, s."""
        return (self.duration if self.profile == "quintic" else 0.0) + max(self.delays)

    def _base(self, tau):
        tau = np.asarray(tau, dtype=float)
        if self.profile == "step":
            return (tau >= 0.0).astype(float)
        return _quintic(tau / self.duration)

    def fraction(self, tau) -> np.ndarray:
        """Fraction of the move (0 to 1) at time ``tau`` (s) after the start."""
        tau = np.asarray(tau, dtype=float)
        return sum(A * self._base(tau - d) for A, d in zip(self.amplitudes, self.delays))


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
        self._start = None

    def reset(self) -> None:
        """Forget the start."""
        self._start = None

    @property
    def started(self) -> bool:
        return self._start is not None

    def start(self, t: float, theta) -> None:
        """Begin the transition at time ``t`` (s) from the joint angles ``theta`` (rad)."""
        self._start = (float(t), np.array(theta, dtype=float)[:2].copy())

    def __call__(self, t: float) -> np.ndarray:
        r = self.x_ref.copy()
        if self._start is not None and self.transition is not None:
            t0, th0 = self._start
            r[:2] = th0 + (self.x_ref[:2] - th0) * float(self.transition.fraction(t - t0))
        return r


class SetpointFeedback:
    """``u = -K (x - r(t))``: state feedback on a moving joint set-point.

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
    """

    def __init__(self, gain, x_ref, transition: SetpointTransition):
        self.gain = np.array(gain, dtype=float)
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
        return -self.gain @ (x - self.reference(t))


def resolve_transition(arm, theta, transition):
    """The transition of a design option: ``"auto"``, a :class:`SetpointTransition` or None.

    ``"auto"`` is a quintic over two periods of the lowest pinned flexible frequency at
    ``theta`` (:func:`transition_duration`).
    """
    if transition is None or isinstance(transition, SetpointTransition):
        return transition
    if transition != "auto":
        raise InputError("transition", transition, "must be 'auto', a SetpointTransition or None")
    from flexcontrol.linear.modal import modal_analysis

    f1 = float(modal_analysis(arm, [theta[1]], joints="pinned", theta1=theta[0]).frequencies_hz[0, 0])
    return SetpointTransition(duration=transition_duration(f1))
