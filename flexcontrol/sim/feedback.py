"""The controller calling convention, and the built-in linear state feedback.

A controller is any callable ``u = controller(t, y)`` returning the two joint torques (N m) at
time ``t`` (s) from the measurement ``y`` (the full state ``x = (q, qd)`` unless a sensor model is
given to :func:`flexcontrol.simulate`). Controllers with memory are objects with ``__call__`` and
``reset()``; the simulator calls ``reset()`` once before the first sample.

A controller that is an affine state feedback over a whole run may say so with
``K, u0 = controller.affine_schedule(times, y0)``: from the first measurement ``y0`` (its
coordinates, at ``times[0]``), its torque at sample ``k`` (time ``times[k]``, s) is
``u0[k] - K @ y_k`` (``K`` shape (2, ny), ``u0`` shape (len(times), 2), N m); a third value
``d`` (an integer >= 0) delays it by ``d`` samples: the torque at sample ``k`` is then
``u0[k - d] - K @ y_(k - d)``, and none before sample ``d``. Without a sensor model the simulator
then computes the feedback in compiled code, as for :class:`LinearStateFeedback` (a set-point
transition on a static gain is such a controller). Design objects, MPC
objects and plans expose the sampled-controller protocol instead (see
:mod:`flexcontrol.sim.simulator`).
"""

from __future__ import annotations

import numpy as np

from flexcontrol.errors import InputError

__all__ = ["LinearStateFeedback"]


class LinearStateFeedback:
    """``u = u_ff - K (x - x_ref)``: a static linear state feedback.

    When simulated without a sensor model it runs entirely in compiled code.

    Parameters
    ----------
    gain : array_like, shape (2, nx)
        Feedback gain K (N m per rad, per m, per rad/s, per m/s).
    x_ref : array_like, shape (nx,), optional
        Reference state (default 0).
    u_ff : array_like, shape (2,), optional
        Constant feedforward torque, N m (default 0).

    Examples
    --------
    >>> import numpy as np
    >>> K = np.zeros((2, 12)); K[0, 0] = K[1, 1] = 1.0
    >>> c = LinearStateFeedback(K, x_ref=np.r_[0.5, np.zeros(11)])
    >>> c(0.0, np.zeros(12)).tolist()
    [0.5, 0.0]
    """

    def __init__(self, gain, x_ref=None, u_ff=None):
        K = np.array(gain, dtype=float)
        if K.ndim != 2 or K.shape[0] != 2:
            raise InputError("gain", K.shape, "must have shape (2, nx)")
        if not np.all(np.isfinite(K)):
            raise InputError("gain", "non-finite", "must be finite")
        nx = K.shape[1]
        xr = np.zeros(nx) if x_ref is None else np.array(x_ref, dtype=float)
        if xr.shape != (nx,):
            raise InputError("x_ref", xr.shape, f"must have shape ({nx},)")
        uf = np.zeros(2) if u_ff is None else np.array(u_ff, dtype=float)
        if uf.shape != (2,):
            raise InputError("u_ff", uf.shape, "must have shape (2,)")
        for a in (K, xr, uf):
            a.setflags(write=False)
        self.gain, self.x_ref, self.u_ff = K, xr, uf

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        return self.u_ff - self.gain @ (np.asarray(y, dtype=float) - self.x_ref)

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def __repr__(self) -> str:
        return f"LinearStateFeedback(gain shape {self.gain.shape})"
