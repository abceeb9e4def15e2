"""Joint actuators: gear, rotor inertia, torque constant, current limit and current loop.

Each joint is driven by a motor through a gear of ratio ``n`` (motor turns per joint turn). The
controller commands a joint torque ``tau_c`` (N m); the drive turns it into a current command
``i_c = tau_c / (n k_t)`` with the torque constant ``k_t`` (N m/A), limited to the current limit
``i_max`` (A), and its current loop makes the current follow with a first-order response of
bandwidth ``f_c`` (Hz, the -3 dB frequency):

    di/dt = 2 pi f_c (i_c - i),      tau = n k_t i,

so that the joint torque follows the (limited) command through ``tau' = a (tau_c - tau)`` with
``a = 2 pi f_c`` (1/s). The torque limit of a joint is therefore ``n k_t i_max`` (and the smaller of
that and ``[limits] torque`` when both are given). Between two controller samples the command is
held, so the simulator integrates the exact response ``tau(t) = tau_c + (tau_k - tau_c)
exp(-a (t - t_k))`` (no extra state to integrate, no step-size limit from the current loop). The
drive starts from rest (``tau = 0``), or, under gravity, from the torques that hold the initial
joint angles.

**Rotor inertia.** Rotor ``i`` (inertia ``J_ri`` about its axis, kg m^2, motor side) turns with its
stator plus ``n_i`` times the joint rate. Rotor 1's stator is the base; rotor 2's stator is carried
at the tip of link 1 and turns with link 2's frame before joint 2, ``theta1 + alpha1`` with
``alpha1 = sum_j phi'_1j(l1) delta_1j`` the tip slope of link 1 (:mod:`flexcontrol.model.kinematics`).
Their kinetic energy is

    T_r = 1/2 J_r1 (n1 theta1')^2 + 1/2 J_r2 (theta1' + alpha1' + n2 theta2')^2
        = 1/2 q'^T (J_r1 n1^2 e1 e1^T + J_r2 a2 a2^T) q',   a2 = e_theta1 + sum_j phi'_1j(l1) e_delta1j + n2 e_theta2,

a constant matrix added to ``B(q)`` (exact for every model kind: the slope enters both the
explicit and the exact kinematics linearly), so it adds no Coriolis or centrifugal terms. This keeps
the cross terms ``n2 J_r2 theta2' (theta1' + alpha1')`` that the common approximation (the reflected
inertia ``n^2 J_r`` on the diagonal only) drops. Hub inertias are the link-side parts (the stator
and the gear's output): a rotor's inertia is not counted in its hub's, while its mass is part of the
hub's mass. The rotors are not part of the tip loads of the clamped-mass modes (the modes are
assumed shapes; the rotors' kinetic energy is added whole, as above, so that it is counted once in
every model kind: the explicit model's unit modal masses already hold the tip loads' share).

The default actuator is an ideal torque source (no rotor inertia, no current limit, an infinitely
fast current loop): the benchmark arm as published.

Examples
--------
>>> a = Actuator(gear_ratio=100.0, rotor_inertia=1e-6, torque_constant=0.05, current_limit=2.0)
>>> round(a.torque_limit, 12), round(a.reflected_inertia, 12)         # n k_t i_max, n^2 J_r
(10.0, 0.01)
>>> Actuator(current_limit=2.0)
Traceback (most recent call last):
...
flexcontrol.errors.ParameterError: current_limit needs torque_constant (the torque per ampere, N m/A) (got 2.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flexcontrol.errors import ParameterError
from flexcontrol.model.loads import _value as _checked
from flexcontrol.model.loads import table_from

__all__ = ["Actuator", "actuator_from", "rotor_inertia_matrix", "torque_limits", "torque_lag_rates",
           "actuator_toml"]

_KEYS = {"gear_ratio", "rotor_inertia", "torque_constant", "current_limit", "current_bandwidth"}


def _value(name: str, v: Any, *, positive: bool, optional: bool = False) -> float | None:
    """:func:`flexcontrol.model.loads._value` (a finite SI number in range), or None if optional."""
    return None if v is None and optional else _checked(name, v, positive=positive)


@dataclass(frozen=True)
class Actuator:
    """The drive of one joint (see the module for the equations).

    Parameters
    ----------
    gear_ratio : float
        Motor turns per joint turn ``n`` (> 0; default 1, a direct drive).
    rotor_inertia : float
        Rotor inertia about its axis ``J_r``, kg m^2, motor side (>= 0; default 0).
    torque_constant : float or None
        Motor torque per ampere ``k_t``, N m/A (> 0), or None: the drive is commanded in torque.
    current_limit : float or None
        Largest current ``i_max``, A (> 0; needs ``torque_constant``), or None: unlimited.
    current_bandwidth : float or None
        Bandwidth ``f_c`` of the current loop, Hz (> 0), or None: an ideal (instantaneous) loop.
    """

    gear_ratio: float = 1.0
    rotor_inertia: float = 0.0
    torque_constant: float | None = None
    current_limit: float | None = None
    current_bandwidth: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "gear_ratio", _value("gear_ratio", self.gear_ratio, positive=True))
        object.__setattr__(self, "rotor_inertia", _value("rotor_inertia", self.rotor_inertia, positive=False))
        for name in ("torque_constant", "current_limit", "current_bandwidth"):
            object.__setattr__(self, name, _value(name, getattr(self, name), positive=True, optional=True))
        if self.current_limit is not None and self.torque_constant is None:
            raise ParameterError("current_limit", self.current_limit,
                                 "needs torque_constant (the torque per ampere, N m/A)")

    @property
    def ideal(self) -> bool:
        """True for an ideal torque source (the default)."""
        return self.rotor_inertia == 0.0 and self.current_limit is None and self.current_bandwidth is None \
            and self.gear_ratio == 1.0 and self.torque_constant is None

    @property
    def reflected_inertia(self) -> float:
        """``n^2 J_r``, kg m^2: the rotor's inertia seen at the joint."""
        return self.gear_ratio ** 2 * self.rotor_inertia

    @property
    def torque_limit(self) -> float | None:
        """``n k_t i_max``, N m, or None without a current limit."""
        if self.current_limit is None:
            return None
        assert self.torque_constant is not None        # checked on construction
        return self.gear_ratio * self.torque_constant * self.current_limit

    @property
    def lag_rate(self) -> float:
        """``a = 2 pi f_c``, 1/s, of the torque's first-order response (0: instantaneous)."""
        return 0.0 if self.current_bandwidth is None else 2.0 * math.pi * self.current_bandwidth

    def to_dict(self) -> dict[str, float]:
        """The ``[actuatorN]`` table of a parameter file (entries that are set)."""
        out = {"gear_ratio": self.gear_ratio, "rotor_inertia": self.rotor_inertia}
        for name in ("torque_constant", "current_limit", "current_bandwidth"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out


def actuator_from(data: Any, key: str) -> Actuator:
    """The :class:`Actuator` of table ``key`` of a parameter file (absent: an ideal torque source)."""
    return table_from(data, key, Actuator, _KEYS)


_UNITS = {"gear_ratio": "motor turns per joint turn", "rotor_inertia": "kg m^2, motor side",
          "torque_constant": "N m/A", "current_limit": "A", "current_bandwidth": "Hz, current loop (-3 dB)"}


def actuator_toml(parameters) -> list[str]:
    """Parameter-file lines of the actuators that are not ideal (none for the ideal arm)."""
    lines: list[str] = []
    for key in ("actuator1", "actuator2"):
        a: Actuator = getattr(parameters, key)
        if not a.ideal:
            lines += ["", f"# drive of joint {key[-1]} (gear, rotor, current limit and loop)", f"[{key}]"]
            lines += [f"{k} = {v!r}  # {_UNITS[k]}" for k, v in a.to_dict().items()]
    return lines


def rotor_inertia_matrix(parameters, modes, nq: int) -> np.ndarray | None:
    """The rotors' constant inertia ``J_r1 n1^2 e1 e1^T + J_r2 a2 a2^T`` (nq, nq), or None if both
    rotors have no inertia (see the module)."""
    a1, a2 = parameters.actuator1, parameters.actuator2
    if a1.rotor_inertia == 0.0 and a2.rotor_inertia == 0.0:
        return None
    B = np.zeros((nq, nq))
    B[0, 0] = a1.reflected_inertia
    v = np.zeros(nq)
    v[0], v[1] = 1.0, a2.gear_ratio
    v[2:2 + modes[0].n] = modes[0].dphi_e
    return B + a2.rotor_inertia * np.outer(v, v)


def torque_limits(parameters) -> np.ndarray | None:
    """Torque limit of each joint, N m (2,): the smaller of ``[limits] torque`` and the drives'
    ``n k_t i_max``; None if neither limits the torque (an unlimited joint gets ``inf``)."""
    drive = [a.torque_limit for a in (parameters.actuator1, parameters.actuator2)]
    given = parameters.limits.torque
    if given is None and drive == [None, None]:
        return None
    out = np.full(2, np.inf) if given is None else np.array(given, dtype=float)
    for j, d in enumerate(drive):
        if d is not None:
            out[j] = min(out[j], d)
    return out


def torque_lag_rates(parameters) -> np.ndarray:
    """``a = 2 pi f_c`` of each joint's drive, 1/s (2,); 0 for an ideal current loop."""
    return np.array([parameters.actuator1.lag_rate, parameters.actuator2.lag_rate])
