"""Designs judged on a plant that is not their design model: the check plant and the loop on it.

A linear design is computed on its design model (two assumed modes per link for the built-in
arm). A real arm has infinitely many modes and little damping, and a loop that is stable on its
own truncation can be unstable on the arm (spillover, Balas 1978). Every linear design is
therefore also judged on a **check plant**: the same arm with :data:`CHECK_EXTRA_MODES` more
modes per link and **no damping at all**, with either torque channel scaled by each factor of
:data:`CHECK_GAINS` (an upper gain margin of 1.5 on the plant, not only on the model). On the
built-in arm at 1 kHz none of the default designs passes it undamped (the elbow sees an inertia
that falls with every added mode); ``docs/spillover.md`` has the measurements.

The loop on the check plant is the sampled loop of the simulator (zero-order hold at the
controller rate, the torque computed from the sample at the start of each period). What the
controller sees is

* for a full-state design ("ideal state"), the check plant's state expressed in the design
  model's coordinates (:func:`flexcontrol.model.plant.state_map`, the projection the simulator
  applies): the higher modes enter only through the joint angles and rates;
* for an output-feedback design (LQG), the physical signals of the check plant: joint encoders
  and root strain gauges, to which *every* mode contributes through its root curvature
  (observation spillover).

The linearisation is taken at rest at the design configuration, where the centrifugal and
Coriolis terms and the axial shortening vanish to first order, so every model kind gives the
same matrices: ``A = [[0, I], [-B^-1 K, -B^-1 D]]``, ``B = [0; B^-1 Q]`` with the mass matrix
of the model with more modes (tested against :func:`flexcontrol.linear.system.linearize_matrices`
of the exact model).

On an undamped plant a mode that no feedback reaches (a mode the joints cannot control, or
the modes the projection hides from an ideal-state design) stays on the unit circle to
round-off; :data:`RADIUS_TOLERANCE` is that round-off, not an allowance for growth.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.design.pd import design_pd
>>> from flexcontrol.design.onplant import on_plant
>>> r = on_plant(design_pd(Arm.from_preset(), theta_ref=(0.5, 0.5)))
>>> r.plant_modes, r.stable, round(r.worst_hz)      # the default PD spills over at the Nyquist rate
(5, False, 500)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from flexcontrol.model.arm import Arm

__all__ = ["CHECK_EXTRA_MODES", "CHECK_GAINS", "RADIUS_TOLERANCE", "CheckModel", "OnPlantResult",
           "check_model", "rest_mass_matrix", "rest_model", "loop_matrix", "plant_loop", "plant_margins", "on_plant", "damping_needed", "DAMPING_STEPS",
           "instantaneous_inertia", "PlantSpread", "RobustStability", "robust_stability"]

#: Modes per link the check plant has beyond the design model's.
CHECK_EXTRA_MODES = 3
#: Torque factors (tau1, tau2) the loop on the check plant must tolerate.
CHECK_GAINS = ((1.0, 1.0), (1.5, 1.0), (1.0, 1.5))
#: Largest |z| accepted on the check plant: round-off on the unit circle (an undamped mode that
#: no feedback reaches), a growth rate of 1e-6 1/s at 1 kHz, not an allowance for growth.
RADIUS_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class CheckModel:
    """The sampled model of the check plant at a configuration and the design model's view of it.

    Attributes
    ----------
    arm : Arm
        The check plant (the design arm with more modes and no damping).
    A, B : ndarray
        Zero-order-hold model at ``dt`` (states ``(q, qd)`` of the check plant).
    S : ndarray
        ``x_design = S x_plant`` (:func:`flexcontrol.model.plant.state_map`).
    sensors : ndarray
        The physical signals ``(theta1, theta2, kappa1, kappa2)`` of the check plant, ``y = sensors x``
        (rad, 1/m).
    dt : float
        Sample period, s.
    """

    arm: Arm
    A: np.ndarray
    B: np.ndarray
    S: np.ndarray
    sensors: np.ndarray
    dt: float


@dataclass(frozen=True)
class OnPlantResult:
    """The loop of a design on the check plant.

    Attributes
    ----------
    plant_modes : int
        Modes per link of the check plant.
    radius : dict
        Spectral radius of the sampled loop for each torque factor pair of :data:`CHECK_GAINS`
        (keys ``"1x1"``, ``"1.5x1"``, ``"1x1.5"``).
    worst_hz : float
        Frequency of the pole of largest modulus at nominal gain, Hz (of the sampled pole).
    stable : bool
        Every radius below ``1 + RADIUS_TOLERANCE``.
    growth_1_s : float
        ``ln(max radius) / dt``: the fastest growth (> 0) or slowest decay (< 0) rate, 1/s.
    """

    plant_modes: int
    radius: dict
    worst_hz: float
    stable: bool
    growth_1_s: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def rest_mass_matrix(arm, theta) -> np.ndarray:
    """The mass matrix ``B(q)`` at rest (deflections zero) at ``theta`` (rad), from the exact
    kinetic energy by polarisation, ``B_ij = T(e_i + e_j) - T(e_i) - T(e_j)`` (T is quadratic in
    the rates), evaluated numerically for all pairs at once: no symbolic model is built, so a
    plant with any number of modes costs milliseconds. With the deflections zero the explicit
    and exact models have the same mass matrix."""
    from flexcontrol.model.equations import NUMPY
    from flexcontrol.model.exact import kinetic_energy

    nq = arm.nq
    i, j = np.triu_indices(nq)
    E = np.eye(nq)
    rates = np.vstack([E, E[i] + E[j]])             # unit rates, then the pairs
    q = [np.full(len(rates), float(theta[0])), np.full(len(rates), float(theta[1]))] + [np.zeros(len(rates))] * (nq - 2)
    T = np.asarray(kinetic_energy(arm.parameters, arm.modes, q, list(rates.T), NUMPY, shortening=False), dtype=float)
    Ti, Tp = T[:nq], T[nq:]
    M = np.zeros((nq, nq))
    M[i, j] = Tp - Ti[i] - Ti[j]
    M[j, i] = M[i, j]
    M[np.diag_indices(nq)] = 2.0 * Ti
    return M


def rest_model(arm, theta, dt: float | None):
    """``(A, B)`` of the arm linearised at rest at ``theta`` (rad), sampled with a zero-order
    hold at ``dt`` (s) or continuous when ``dt`` is None."""
    nq = arm.nq
    M = rest_mass_matrix(arm, theta)
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * nq, 2 * nq))
    A[:nq, nq:] = np.eye(nq)
    A[nq:, :nq] = -Minv @ arm.stiffness_matrix
    A[nq:, nq:] = -Minv @ arm.damping_matrix
    B = np.vstack([np.zeros((nq, 2)), Minv @ arm.input_matrix])
    if dt is None:
        return A, B
    from scipy.linalg import expm

    n = 2 * nq
    E = np.zeros((n + 2, n + 2))
    E[:n, :n], E[:n, n:] = A, B
    E = expm(E * dt)
    return E[:n, :n], E[:n, n:]


def _check_arm(arm, extra: int, damping: float = 0.0):
    from flexcontrol.model.arm import Arm
    from flexcontrol.model.parameters import MAX_MODES

    p = arm.parameters
    links = []
    for link in (p.link1, p.link2):
        n = min(MAX_MODES, link.modes + extra)
        links.append(dataclasses.replace(link, modes=n, damping=(float(damping),) * n if damping else ()))
    return Arm(dataclasses.replace(p, link1=links[0], link2=links[1]), model="explicit")


_CACHE: dict = {}


def check_model(arm, theta, rate: float, *, extra: int = CHECK_EXTRA_MODES, damping: float = 0.0) -> CheckModel:
    """The :class:`CheckModel` of ``arm`` at ``theta`` (rad) sampled at ``rate`` (Hz), cached;
    ``damping`` (dimensionless) puts that modal damping ratio on every mode instead of none."""
    from flexcontrol.linear.system import root_curvature_matrix
    from flexcontrol.model.plant import state_map

    key = (arm.parameters, tuple(m.n for m in arm.modes), float(theta[0]), float(theta[1]), float(rate), int(extra),
           float(damping))
    if key in _CACHE:
        return _CACHE[key]
    plant = _check_arm(arm, extra, damping)
    dt = 1.0 / rate
    A, B = rest_model(plant, theta, dt)
    nq = plant.nq
    sensors = np.zeros((4, 2 * nq))
    sensors[:2, :2] = np.eye(2)
    sensors[2:, :nq] = root_curvature_matrix(plant)
    if len(_CACHE) > 64:
        _CACHE.clear()
    _CACHE[key] = CheckModel(arm=plant, A=A, B=B, S=state_map(arm, plant), sensors=sensors, dt=dt)
    return _CACHE[key]


def instantaneous_inertia(arm, theta) -> np.ndarray:
    """The inertia each joint sees at the instant of a torque impulse, ``1 / (B^-1)_ii``, kg m^2:
    the joint's inertia with every modelled deflection free. It falls as modes are added when a
    joint drives a link end without rotary inertia of its own (the elbow of an arm whose elbow
    stator has none), and it bounds the rate gain a sampled loop can use on that joint."""
    q = np.zeros(arm.nq)
    q[:2] = theta
    H = np.linalg.inv(np.asarray(arm.mass_matrix(q), dtype=float))
    return 1.0 / np.diag(H)[:2]


def _realisation(design):
    """``(Ac, Bc, Cc, Dc, measured)`` of the design's controller in deviation form (discrete, at
    its rate): ``xc+ = Ac xc + Bc y``, ``u = Cc xc + Dc y``; ``measured`` is ``"state"``
    (full state in the design model's coordinates) or ``"sensors"`` (encoders and gauges)."""
    from flexcontrol.design.estimation import LQGController

    ctrl = design.controller
    if isinstance(ctrl, LQGController):
        K, M, Ad, Bd, C = ctrl.K, ctrl.M, ctrl.Ad, ctrl.Bd, ctrl.C
        F = Ad - Bd @ K
        IMC = np.eye(Ad.shape[0]) - M @ C
        return F @ IMC, F @ M, -K @ IMC, -K @ M, "sensors"
    K = np.asarray(design.gain, dtype=float)
    nx = 2 * design.arm.nq
    if K.shape[1] != nx:
        raise ValueError(f"design {design.name!r} has controller states the check does not model")
    return np.zeros((0, 0)), np.zeros((0, nx)), np.zeros((2, 0)), -K, "state"


def loop_matrix(design, model: CheckModel, gains=(1.0, 1.0)) -> np.ndarray:
    """State matrix of the design's sampled loop on the check plant, torques scaled by ``gains``."""
    Ac, Bc, Cc, Dc, measured = _realisation(design)
    Cm = model.S if measured == "state" else model.sensors
    Bp = model.B @ np.diag(np.asarray(gains, dtype=float))
    return np.block([[model.A + Bp @ Dc @ Cm, Bp @ Cc], [Bc @ Cm, Ac]])


#: Damping ratios tried by :func:`damping_needed`, smallest first.
DAMPING_STEPS = (0.0, 0.0025, 0.005, 0.01, 0.02, 0.05, 0.1)


def damping_needed(design, *, extra: int = CHECK_EXTRA_MODES) -> float:
    """The smallest modal damping ratio of :data:`DAMPING_STEPS` on every check-plant mode with
    which the design's loop is stable (with either torque scaled by 1.5), or inf."""
    for z in DAMPING_STEPS:
        if on_plant(design, extra=extra, damping=z).stable:
            return z
    return math.inf


def plant_loop(design, model: CheckModel):
    """The design's sampled loop on the check plant broken at the plant input, as a
    :class:`~flexcontrol.design.base.LoopModel` (plant states, then the controller's), for
    :func:`~flexcontrol.design.margins.loop_margins`."""
    from flexcontrol.design.base import LoopModel

    Ac, Bc, Cc, Dc, measured = _realisation(design)
    Cm = model.S if measured == "state" else model.sensors
    n, nc = model.A.shape[0], Ac.shape[0]
    A = np.block([[model.A, np.zeros((n, nc))], [Bc @ Cm, Ac]])
    B = np.vstack([model.B, np.zeros((nc, 2))])
    C = -np.hstack([Dc @ Cm, Cc])
    return LoopModel(A=A, B=B, C=C, dt=model.dt)


def plant_margins(design, *, extra: int = CHECK_EXTRA_MODES):
    """:func:`~flexcontrol.design.margins.loop_margins` of the design's loop on its check plant
    (``status="unstable"`` and no margins when that loop is unstable)."""
    from flexcontrol.design.margins import loop_margins

    model = check_model(design.arm, design.theta, design.rate, extra=extra)
    return loop_margins(design.arm, dataclasses.replace(design, loop=plant_loop(design, model)), disk=False,
                        peaks=False)


def on_plant(design, *, extra: int = CHECK_EXTRA_MODES, damping: float = 0.0) -> OnPlantResult:
    """The design's loop on its check plant (see the module docstring).

    Parameters
    ----------
    design : Design
        A linear design (static state feedback or LQG).
    extra : int
        Modes per link beyond the design model's.
    damping : float
        Modal damping ratio of every check-plant mode (default none).

    Returns
    -------
    OnPlantResult
    """
    model = check_model(design.arm, design.theta, design.rate, extra=extra, damping=damping)
    radius, worst = {}, math.nan
    for g in CHECK_GAINS:
        z = np.linalg.eigvals(loop_matrix(design, model, g))
        i = int(np.argmax(np.abs(z)))
        radius[f"{g[0]:g}x{g[1]:g}"] = float(abs(z[i]))
        if g == (1.0, 1.0):
            worst = float(abs(np.angle(z[i])) / (2 * math.pi * model.dt))
    rmax = max(radius.values())
    return OnPlantResult(plant_modes=model.arm.modes[0].n, radius=radius, worst_hz=worst,
                         stable=bool(rmax < 1.0 + RADIUS_TOLERANCE), growth_1_s=float(math.log(rmax) / model.dt))


# ---------------------------------------------------------------------- robust stability over a plant set
@dataclass(frozen=True)
class PlantSpread:
    """The plant set of :func:`robust_stability`: each plant draws, uniformly and independently,

    Attributes
    ----------
    payload : (float, float)
        Factor range on the payload mass and inertia (dimensionless).
    stiffness : (float, float)
        Factor range on each link's flexural rigidity EI, drawn per link.
    modes : (int, int)
        Range of modes per link of the plant (inclusive).
    damping : (float, float)
        Range of the modal damping ratio of every plant mode (dimensionless).
    delay : (int, int)
        Range of extra input delay, in controller samples (inclusive).
    """

    payload: tuple = (0.5, 1.5)
    stiffness: tuple = (0.8, 1.2)
    modes: tuple = (3, 5)
    damping: tuple = (0.0, 0.02)
    delay: tuple = (0, 1)


@dataclass(frozen=True)
class RobustStability:
    """A design's loop over a sampled plant set.

    Attributes
    ----------
    fraction_stable : float
        Fraction of the plants on which the sampled loop is stable.
    worst_radius : float
        Largest spectral radius over the set.
    worst_plant : dict
        The draw of that plant (payload and EI factors, modes, damping ratio, delay samples).
    samples : int
        Plants drawn.
    """

    fraction_stable: float
    worst_radius: float
    worst_plant: dict
    samples: int


def _variant(arm, draw):
    p = arm.parameters
    pay = dataclasses.replace(p.payload, mass=p.payload.mass * draw["payload"], inertia=p.payload.inertia * draw["payload"])
    links = [dataclasses.replace(link, flexural_rigidity=link.flexural_rigidity * draw[f"ei{i}"], modes=draw["modes"],
                                 damping=(draw["damping"],) * draw["modes"])
             for i, link in ((1, p.link1), (2, p.link2))]
    from flexcontrol.model.arm import Arm

    return Arm(dataclasses.replace(p, link1=links[0], link2=links[1], payload=pay), model="explicit")


#: Drawn check plants kept per process (:func:`_sampled_plant`).
MAX_SAMPLED = 512
_SAMPLED: dict = {}


def _sampled_plant(arm, theta: tuple, dt: float, draw: tuple) -> CheckModel:
    """The check model of one drawn plant (the same draws recur for every design on an arm: each
    is built once per process)."""
    key = (repr(arm.parameters), arm.model, theta, dt, draw)
    model = _SAMPLED.get(key)
    if model is None:
        if len(_SAMPLED) >= MAX_SAMPLED:
            _SAMPLED.clear()
        model = _SAMPLED[key] = _build_sampled_plant(arm, theta, dt, draw)
    return model


def _build_sampled_plant(arm, theta: tuple, dt: float, draw: tuple) -> CheckModel:
    from flexcontrol.linear.system import root_curvature_matrix
    from flexcontrol.model.plant import state_map

    plant = _variant(arm, dict(draw))
    A, B = rest_model(plant, theta, dt)
    sensors = np.zeros((4, 2 * plant.nq))
    sensors[:2, :2] = np.eye(2)
    sensors[2:, :plant.nq] = root_curvature_matrix(plant)
    S = state_map(arm, plant)
    for a in (A, B, sensors, S):
        a.setflags(write=False)
    return CheckModel(arm=plant, A=A, B=B, S=S, sensors=sensors, dt=dt)


def _delayed(A, B, Cfull, delay):
    """Closed loop with ``delay`` samples between the controller's torque and the plant."""
    if delay == 0:
        return A - B @ Cfull
    n, m = A.shape[0], B.shape[1]
    N = n + delay * m
    M = np.zeros((N, N))
    M[:n, :n] = A
    M[:n, n + (delay - 1) * m:] = B                  # the oldest stored torque reaches the plant
    M[n:n + m, :n] = -Cfull                          # the newest torque enters the buffer
    for k in range(1, delay):
        M[n + k * m:n + (k + 1) * m, n + (k - 1) * m:n + k * m] = np.eye(m)
    return M


def robust_stability(design, *, spread: PlantSpread = PlantSpread(), samples: int = 64, seed: int = 0
                     ) -> RobustStability:
    """The design's sampled loop on ``samples`` plants drawn from ``spread`` (at the design
    configuration, linearised at rest; the controller sees each plant as on the check plant).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> from flexcontrol.design.lqr import design_lqr
    >>> r = robust_stability(design_lqr(Arm.from_preset(), theta_ref=(0.5, 0.5)), samples=4)
    >>> r.samples, 0.0 <= r.fraction_stable <= 1.0
    (4, True)
    """
    rng = np.random.default_rng(seed)
    stable, worst, worst_draw = 0, -math.inf, {}
    dt = 1.0 / design.rate
    for _ in range(int(samples)):
        draw = {"payload": float(rng.uniform(*spread.payload)), "ei1": float(rng.uniform(*spread.stiffness)),
                "ei2": float(rng.uniform(*spread.stiffness)), "modes": int(rng.integers(spread.modes[0], spread.modes[1] + 1)),
                "damping": float(rng.uniform(*spread.damping)), "delay": int(rng.integers(spread.delay[0], spread.delay[1] + 1))}
        model = _sampled_plant(design.arm, tuple(float(v) for v in np.ravel(design.theta)), dt,
                               tuple((k, v) for k, v in sorted(draw.items()) if k != "delay"))
        loop = plant_loop(design, model)
        r = float(np.max(np.abs(np.linalg.eigvals(_delayed(loop.A, loop.B, loop.C, draw["delay"])))))
        stable += r < 1.0 + RADIUS_TOLERANCE
        if r > worst:
            worst, worst_draw = r, draw
    return RobustStability(fraction_stable=stable / max(1, int(samples)), worst_radius=worst, worst_plant=worst_draw,
                           samples=int(samples))
