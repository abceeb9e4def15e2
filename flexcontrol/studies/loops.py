"""The perturbed loop of the Monte Carlo: torque-gain errors and a delay the design does not know,
every controller's input and output at one loop rate (equal terms).

A slower controller (an MPC at 100 Hz) is evaluated on every ``LOOP_RATE / rate``-th loop sample
and its torque held in between; the delay is one loop sample, :data:`DELAY_S` seconds, for every
controller.
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["LOOP_RATE", "DELAY_S", "PerturbedLoop", "loop_controller"]

#: Input/output rate of every Monte Carlo loop, Hz, and its delay (one loop sample), s.
LOOP_RATE = 1000.0
DELAY_S = 1.0 / LOOP_RATE


class PerturbedLoop:
    """``u = g * controller(t, y)`` at the loop rate, with an optional delay of one loop sample
    (the actuator the design does not know).

    Parameters
    ----------
    controller : callable
        ``u = controller(t, y)`` (N m).
    gain : array_like, shape (2,)
        Torque gain per actuator.
    delay : bool
        Apply each torque one loop sample late.
    every : int
        Evaluate the controller on every ``every``-th loop sample (its rate is the loop rate
        over ``every``) and hold its torque in between.
    """

    def __init__(self, controller, gain, delay: bool, every: int = 1):
        self.controller, self.gain, self.delay = controller, np.asarray(gain, dtype=float), bool(delay)
        self.every = int(every)
        self._held = np.zeros(2)
        self._command = np.zeros(2)
        self._k = 0
        if self.every == 1 and hasattr(controller, "affine_schedule"):
            self.affine_schedule = self._affine_schedule       # the simulator's compiled path
        if self.every == 1 and hasattr(controller, "linear_schedule"):
            self.linear_schedule = self._linear_schedule       # likewise for an observer-based design

    def _linear_schedule(self, times, y0):
        """The controller's linear schedule with this loop's torque gain and delay."""
        out = dict(self.controller.linear_schedule(times, y0))
        out.update(gain=self.gain.copy(), delay=int(self.delay))
        return out

    def _affine_schedule(self, times, y0):
        """``(g K, g u0, delay)``: the scaled affine feedback of the controller, one sample late
        with the delay (see :mod:`flexcontrol.sim.feedback`)."""
        K, u0 = self.controller.affine_schedule(times, y0)[:2]
        return (self.gain[:, None] * np.asarray(K, dtype=float), np.asarray(u0, dtype=float) * self.gain,
                int(self.delay))

    def reset(self) -> None:
        if hasattr(self.controller, "reset"):
            self.controller.reset()
        self._held = np.zeros(2)
        self._command = np.zeros(2)
        self._k = 0

    def __call__(self, t, y):
        if self._k % self.every == 0:
            self._command = self.gain * np.asarray(self.controller(t, y), dtype=float)
        self._k += 1
        u = self._command
        if not self.delay:
            return u
        out, self._held = self._held, u
        return out


def loop_controller(ctrl, gain, delay: bool):
    """``ctrl`` (a :class:`~flexcontrol.controllers.Controller`) in the perturbed loop at :data:`LOOP_RATE`."""
    every = LOOP_RATE / float(ctrl.rate)
    if abs(every - round(every)) > 1e-9 or round(every) < 1:
        raise ValueError(f"controller rate {ctrl.rate} Hz does not divide the loop rate {LOOP_RATE} Hz")
    loop = PerturbedLoop(ctrl.controller, gain, delay, every=int(round(every)))
    return dataclasses.replace(ctrl, controller=loop, rate=LOOP_RATE), loop
