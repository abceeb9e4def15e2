"""The declared interfaces of the simulator: the control law, the sampled controller and the plant.

These are :class:`typing.Protocol` classes: a class satisfies one by having its members, without
inheriting from it. They state, for type checkers and for ``isinstance`` (all are
``runtime_checkable``; at run time only the presence of the members is checked, not their
signatures), the conventions :func:`flexcontrol.simulate` relies on:

* :class:`ControlLaw`: ``u = law(t, y)``, the two joint torques (N m) at sample time ``t`` (s)
  from the measurement ``y`` (see :mod:`flexcontrol.sim.feedback`);
* :class:`StatefulControlLaw`: a control law with memory, ``reset()`` once before a run;
* :class:`AffineScheduledLaw`: a control law that declares itself an affine state feedback over a
  whole run (``affine_schedule(times, y0)``), computed by the simulator in compiled code;
* :class:`Sensor`: ``y = sensor(t, x)``, what the controller sees of the state;
* :class:`SampledController`: an object carrying a control law with its rate, sensor model,
  design model and torque limit (designs, MPC objects, registry controllers, plan trackers);
  :class:`FeedforwardController` adds a feedforward torque ``u_ff = feedforward(t)``;
* :class:`Plant`: what the simulator, the metrics and the plots ask of a plant, shared by
  :class:`~flexcontrol.model.arm.Arm` and :class:`~flexcontrol.model.fem.FEMPlant`.

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm, LinearStateFeedback, design_lqr
>>> isinstance(LinearStateFeedback(np.zeros((2, 12))), StatefulControlLaw)
True
>>> d = design_lqr(Arm.from_preset(), theta_ref=(0.5, 0.5))
>>> isinstance(d, SampledController), isinstance(d.controller, ControlLaw)
(True, True)
>>> isinstance(Arm.from_preset(), Plant)
True
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from flexcontrol.model.arm import Arm

__all__ = ["ControlLaw", "StatefulControlLaw", "AffineScheduledLaw", "LinearScheduledLaw", "Sensor", "LinearSensor",
           "SampledController", "FeedforwardController", "Plant"]


@runtime_checkable
class ControlLaw(Protocol):
    """``u = law(t, y)``: the two joint torques (N m) at sample time ``t`` (s) from the measurement ``y``.

    ``y`` is the full state ``x = (q, qd)`` in the design model's coordinates unless a sensor model
    gives something else. The simulator calls it once per sample, in time order, with positional
    arguments.
    """

    def __call__(self, t: float, y: np.ndarray, /) -> ArrayLike:
        """The torques (2,), N m."""
        ...


@runtime_checkable
class StatefulControlLaw(ControlLaw, Protocol):
    """A control law with memory: the simulator calls ``reset()`` once before the first sample."""

    def reset(self) -> None:
        """Forget the state of the previous run."""
        ...


@runtime_checkable
class AffineScheduledLaw(ControlLaw, Protocol):
    """A control law that is an affine state feedback over a whole run.

    ``K, u0 = law.affine_schedule(times, y0)`` (or ``K, u0, d``): its torque at sample ``k`` is
    ``u0[k] - K @ y_k``, delayed by ``d`` samples if a third value is given (see
    :mod:`flexcontrol.sim.feedback`). Without a sensor model the simulator computes it in
    compiled code instead of calling the law at each sample.
    """

    def affine_schedule(self, times: np.ndarray, y0: np.ndarray, /) -> tuple[Any, ...]:
        """``(K, u0)`` or ``(K, u0, delay)``: gain (2, ny), torques (len(times), 2) in N m, samples."""
        ...


@runtime_checkable
class LinearScheduledLaw(ControlLaw, Protocol):
    """A control law that is a linear dynamic system over a whole run (an observer-based design).

    ``law.linear_schedule(times, y0)`` gives ``A, B, C, D``, offsets ``e`` (n, nc) and ``f``
    (n, 2) N m, the initial state ``xi0`` and the output offset ``ylin``: with ``dy = y - ylin``,
    ``u_k = C xi + D dy + f_k`` and ``xi <- A xi + B dy + e_k`` (optionally ``gain`` (2,) and
    ``delay`` (0 or 1 sample) on the torque). With a :class:`LinearSensor` the simulator runs the
    samples in compiled code.
    """

    def linear_schedule(self, times: np.ndarray, y0: np.ndarray, /) -> dict:
        """The system over the samples ``times`` (s) from the first reading ``y0``."""
        ...


@runtime_checkable
class LinearSensor(Protocol):
    """A sensor ``y = C q + noise`` whose samples over a run are known in advance.

    ``sensor.linear_schedule(times)`` gives ``C`` (ny, nq) on the design coordinates, ``noise``
    (n, ny) in the outputs' units or None, and ``resolution`` (ny) quantisation steps (0: none).
    """

    def __call__(self, t: float, x: np.ndarray, /) -> np.ndarray:
        """The measurement vector."""
        ...

    def linear_schedule(self, times: np.ndarray, /) -> dict:
        """The sensor's matrix, noise and resolution over the samples ``times`` (s)."""
        ...


@runtime_checkable
class Sensor(Protocol):
    """``y = sensor(t, x)``: the measurement at time ``t`` (s) of the state ``x`` (design coordinates)."""

    def __call__(self, t: float, x: np.ndarray, /) -> np.ndarray:
        """The measurement vector."""
        ...


@runtime_checkable
class SampledController(Protocol):
    """A control law with the facts the simulator needs to run it at its own rate.

    ``simulate(plant, q0, controller=obj)`` samples ``obj.controller`` at ``obj.rate`` (Hz),
    feeds it ``obj.sensor(t, x)`` (or the full state when None), maps the plant's state onto
    ``obj.arm`` (the design model; None: the plant's own coordinates) and saturates the torque at
    ``obj.torque_limit`` (N m, or None for the plant's limits). The simulator also accepts
    objects that carry only some of these (it then uses its defaults); the shipped ones carry all.
    """

    @property
    def controller(self) -> ControlLaw:
        """The control law ``u = controller(t, y)``."""
        ...

    @property
    def rate(self) -> float:
        """Sample rate, Hz."""
        ...

    @property
    def sensor(self) -> Sensor | None:
        """The sensor model, or None for full-state feedback."""
        ...

    @property
    def arm(self) -> Arm | None:
        """The design model, or None."""
        ...

    @property
    def torque_limit(self) -> ArrayLike | None:
        """Saturation ``(|u1|, |u2|)``, N m, or None."""
        ...


@runtime_checkable
class FeedforwardController(SampledController, Protocol):
    """A sampled controller with a feedforward torque added to its feedback."""

    @property
    def feedforward(self) -> Any:
        """``u_ff = feedforward(t)`` (N m; vectorised over an array of times where it can be), or None."""
        ...


@runtime_checkable
class Plant(Protocol):
    """The plant interface: coordinates, geometry and kinematics of an arm model.

    Shared by the modal models (:class:`~flexcontrol.model.arm.Arm`) and the finite-element arm
    (:class:`~flexcontrol.model.fem.FEMPlant`, through its view), so that simulation results,
    metrics and plots need no more of a plant than this. Coordinates are ``q = (theta1, theta2,
    delta_1.., delta_2..)`` (rad, m).
    """

    @property
    def model(self) -> str:
        """Model kind (``"explicit"``, ``"exact"``, ``"fem"``)."""
        ...

    @property
    def nq(self) -> int:
        """Number of coordinates."""
        ...

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the states ``(q, qd)``."""
        ...

    @property
    def lengths(self) -> tuple[float, float]:
        """Link lengths, m."""
        ...

    @property
    def highest_frequency_hz(self) -> float:
        """Highest natural frequency at rest with free joints, Hz."""
        ...

    def rest_state(self, theta: Any = ..., /) -> np.ndarray:
        """The state at rest at joint angles ``theta`` (rad)."""
        ...

    def tip_position(self, q: np.ndarray, /) -> np.ndarray:
        """Tip position (x, y) of the coordinates ``q``, m."""
        ...

    def tip_deflections(self, q: np.ndarray, /) -> np.ndarray:
        """Tip deflection of each link, m."""
        ...

    def joint2_position(self, q: np.ndarray, /) -> np.ndarray:
        """Position of the elbow, m."""
        ...
