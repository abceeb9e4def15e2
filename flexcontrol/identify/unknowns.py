"""The unknowns an identification can estimate, each a positive physical parameter.

Every unknown is fitted as the logarithm of its value over a reference (its start value, or a
floor where the start is zero), so all are relative, positive and of one scale to the optimiser.

==========================  ===========  ==========================================================
name                        unit         start (reference) and bounds
==========================  ===========  ==========================================================
link1/2.flexural_rigidity   N m^2        the start arm's; 0.1 to 10 times it
payload.mass                kg           the start's, at least 0.1 link-2 masses; 0.1 to 10 times
damping (or damping.linkN)  (ratio)      the start's largest ratio, else 0.005; 1e-5 to 0.5
joint1/2.viscous            N m s/rad    the start's, else 1e-4; 1e-8 to 10
joint1/2.coulomb            N m          the start's, else 1e-4; 1e-8 to 10 (stiction keeps its
                                         ratio to Coulomb friction)
hub1/2.inertia              kg m^2       the start's, at least a tenth of the link's own joint
                                         inertia; 0.1 to 10 times
==========================  ===========  ==========================================================
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

__all__ = ["Unknown", "unknowns_for", "START_DAMPING", "DAMPING_BOUNDS", "FACTOR_BOUNDS", "START_FRICTION",
           "FRICTION_BOUNDS"]

#: Damping ratio a fit starts from when the start arm has none (a lightly damped structure).
START_DAMPING = 0.005
#: Bounds of the damping ratio estimated.
DAMPING_BOUNDS = (1e-5, 0.5)
#: Bounds on EI and payload mass, as factors of their reference values.
FACTOR_BOUNDS = (0.1, 10.0)
#: Friction coefficient a fit starts from when the start arm has none (N m s/rad, N m).
START_FRICTION = 1e-4
#: Bounds of the friction coefficients estimated (N m s/rad, N m).
FRICTION_BOUNDS = (1e-8, 10.0)


@dataclass(frozen=True)
class Unknown:
    """One estimated parameter: how to read it from and write it into ArmParameters."""

    name: str
    unit: str
    start: float
    ref: float
    bounds: tuple[float, float]
    set: Callable

    def scaled(self, value: float) -> float:
        """The optimiser's variable of ``value``: ``log(value / ref)``."""
        return math.log(value / self.ref)

    def value(self, x: float) -> float:
        """The physical value of scaled variable ``x``."""
        return self.ref * math.exp(x)


def _link(p, key, **changes):
    return dataclasses.replace(p, **{key: dataclasses.replace(getattr(p, key), **changes)})


def _set_damping(p, z, keys=("link1", "link2")):
    for key in keys:
        p = _link(p, key, damping=(float(z),) * getattr(p, key).modes)
    return p


def _set_coulomb(key, ratio):
    return lambda p, v: _link(p, key, coulomb=float(v), stiction=float(v) * ratio)


def _factor(name, unit, start, ref, setter) -> Unknown:
    return Unknown(name, unit, start, ref, (FACTOR_BOUNDS[0] * ref, FACTOR_BOUNDS[1] * ref), setter)


def unknowns_for(p, *, damping: str = "all", friction: bool = False, hubs: bool = False) -> list[Unknown]:
    """The unknowns of a fit from start parameters ``p`` (see the module's table).

    Parameters
    ----------
    p : ArmParameters
        Start parameters.
    damping : {"all", "per-link"}
        One damping ratio for every mode, or one per link.
    friction : bool
        Also estimate each joint's viscous and Coulomb friction.
    hubs : bool
        Also estimate each hub's rotary inertia.

    Returns
    -------
    list of Unknown
    """
    out = [_factor(f"{k}.flexural_rigidity", "N m^2", getattr(p, k).flexural_rigidity,
                   getattr(p, k).flexural_rigidity,
                   lambda q, v, k=k: _link(q, k, flexural_rigidity=float(v))) for k in ("link1", "link2")]
    ref = max(p.payload.mass, 0.1 * p.link2.mass)
    out.append(_factor("payload.mass", "kg", p.payload.mass, ref, lambda q, v: _link(q, "payload", mass=float(v))))
    z = [max(p.link1.damping), max(p.link2.damping)]
    z = [zi if zi > 0 else START_DAMPING for zi in z]
    if damping == "per-link":
        out += [Unknown(f"damping.{k}", "", zi, zi, DAMPING_BOUNDS, lambda q, v, k=k: _set_damping(q, v, (k,)))
                for k, zi in zip(("link1", "link2"), z)]
    else:
        out.append(Unknown("damping", "", max(z), max(z), DAMPING_BOUNDS, _set_damping))
    if friction:
        for k in ("joint1", "joint2"):
            f = getattr(p, k)
            b = f.viscous if f.viscous > 0 else START_FRICTION
            c = f.coulomb if f.coulomb > 0 else START_FRICTION
            ratio = f.stiction / f.coulomb if f.coulomb > 0 else 1.0
            out.append(Unknown(f"{k}.viscous", "N m s/rad", b, b, FRICTION_BOUNDS,
                               lambda q, v, k=k: _link(q, k, viscous=float(v))))
            out.append(Unknown(f"{k}.coulomb", "N m", c, c, FRICTION_BOUNDS, _set_coulomb(k, ratio)))
    if hubs:
        for k, link in (("hub1", p.link1), ("hub2", p.link2)):
            j = getattr(p, k).inertia
            out.append(_factor(f"{k}.inertia", "kg m^2", j, max(j, 0.1 * link.joint_inertia),
                               lambda q, v, k=k: _link(q, k, inertia=float(v))))
    return out
