"""Physical parameters of a planar two-link flexible arm, as immutable validated values.

All quantities are SI: metres, kilograms, kg m^2, N m^2, N m, radians.

The links are uniform Euler-Bernoulli beams, so a link's mass, centre-of-mass distance
and inertia about its joint follow from its length and linear density
(``m = rho l``, ``d = l / 2``, ``J_o = rho l^3 / 3``). A parameter file may state them; they are
then checked against the uniform-beam values (relative tolerance :data:`CONSISTENCY_RTOL`).

Examples
--------
>>> from flexcontrol.model.parameters import ArmParameters
>>> p = ArmParameters.from_preset("deluca-siciliano-1991")
>>> round(p.link2.mass, 12), p.link2.com
(0.1, 0.25)
>>> import dataclasses
>>> dataclasses.replace(p.link1, flexural_rigidity=-1.0)
Traceback (most recent call last):
...
flexcontrol.errors.ParameterError: flexural_rigidity must be > 0 (got -1.0)
"""

from __future__ import annotations

import hashlib
import math
import tomllib
import warnings
import dataclasses
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from flexcontrol import checks
from flexcontrol.checks import positive
from flexcontrol.errors import FlexcontrolWarning, ParameterError
from flexcontrol.model.actuators import Actuator, actuator_from, actuator_toml
from flexcontrol.model.loads import JointFriction, friction_from, gravity_from

__all__ = [
    "Link",
    "Hub",
    "Payload",
    "Limits",
    "ArmParameters",
    "PRESETS",
    "CONSISTENCY_RTOL",
    "MAX_MODES",
    "with_modes",
]

#: Largest parameter file read, bytes (a parameter file is a few hundred bytes).
MAX_FILE_BYTES = 1_000_000

#: Relative tolerance for stated masses, centre-of-mass distances and joint inertias against
#: the uniform-beam values. The published table prints J_o = 0.008333 for 1/120 = 0.0083333...,
#: a relative difference of 4e-5; 1e-3 accepts such rounding and rejects real inconsistencies.
CONSISTENCY_RTOL = 1e-3

#: Largest number of assumed modes per link accepted.
MAX_MODES = 8

#: A payload heavier than this many times the total link mass is accepted with a warning.
HEAVY_PAYLOAD_RATIO = 10.0

PRESETS = ("deluca-siciliano-1991",)


#: Range of magnitudes of a dimensional parameter (length, density, flexural rigidity, a hub's or
#: the payload's mass and inertia), SI units; 0 stays allowed where it is. Within it every derived
#: quantity (rho l^3 / 3, m l^2, EI / (rho l^4), ...) is a normal double (between 1e-72 and 1e72);
#: beyond it they overflow to inf or underflow to 0, and the model divides by them.
MAGNITUDE_RANGE = (1e-12, 1e12)


def _number(field_name: str, value: Any) -> float:
    return checks.number(field_name, value, error=ParameterError)


def _pos(field_name: str, value: Any) -> float:
    """``value`` as a float > 0 (a parameter file's number: ParameterError otherwise)."""
    return positive(field_name, _number(field_name, value), error=ParameterError, reason="must be > 0")


def _nonnegative(field_name: str, value: Any) -> float:
    x = _number(field_name, value)
    if x < 0.0:
        raise ParameterError(field_name, value, "must be >= 0")
    return x


def _physical(field_name: str, x: float) -> float:
    """``x`` (a checked number >= 0) unless it is non-zero and outside :data:`MAGNITUDE_RANGE`."""
    lo, hi = MAGNITUDE_RANGE
    if x != 0.0 and not lo <= x <= hi:
        raise ParameterError(field_name, x, f"must lie between {lo:g} and {hi:g} in SI units (beyond, the "
                                            "model's derived quantities overflow or underflow)")
    return x


def _prefixed(prefix: str, err: ParameterError) -> ParameterError:
    return ParameterError(f"{prefix}.{err.field}", err.value, err.reason)


@dataclass(frozen=True)
class Link:
    """One flexible link: a uniform Euler-Bernoulli beam clamped at its hub.

    Parameters
    ----------
    length : float
        Link length l, m (> 0).
    density : float
        Linear mass density rho, kg/m (> 0).
    flexural_rigidity : float
        Flexural rigidity EI, N m^2 (> 0).
    modes : int
        Number of assumed modes (1 to :data:`MAX_MODES`; the explicit model uses 2).
    damping : tuple of float
        Modal damping ratios zeta_j, one per mode (dimensionless, 0 <= zeta <= 1). Empty means
        all zero.
    """

    length: float
    density: float
    flexural_rigidity: float
    modes: int = 2
    damping: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        for name in ("length", "density", "flexural_rigidity"):
            object.__setattr__(self, name, _physical(name, _pos(name, getattr(self, name))))
        if isinstance(self.modes, bool) or not isinstance(self.modes, int):
            raise ParameterError("modes", self.modes, "must be an integer")
        if not 1 <= self.modes <= MAX_MODES:
            raise ParameterError("modes", self.modes, f"must be between 1 and {MAX_MODES}")
        damping = self.damping
        if isinstance(damping, (int, float)) and not isinstance(damping, bool):
            damping = (damping,) * self.modes
        if not isinstance(damping, (list, tuple)):
            raise ParameterError("damping", damping, "must be a list of ratios, one per mode")
        if len(damping) == 0:
            damping = (0.0,) * self.modes
        if len(damping) != self.modes:
            raise ParameterError(
                "damping", list(damping), f"must have one ratio per mode ({self.modes})"
            )
        checked = []
        for j, z in enumerate(damping):
            zj = _nonnegative(f"damping[{j}]", z)
            if zj > 1.0:
                raise ParameterError(f"damping[{j}]", z, "must be <= 1")
            checked.append(zj)
        object.__setattr__(self, "damping", tuple(checked))

    @property
    def mass(self) -> float:
        """Link mass m = rho l, kg."""
        return self.density * self.length

    @property
    def com(self) -> float:
        """Distance d of the centre of mass from the joint axis, m (l / 2)."""
        return 0.5 * self.length

    @property
    def joint_inertia(self) -> float:
        """Inertia J_o of the undeformed link about its joint axis, kg m^2 (rho l^3 / 3)."""
        return self.density * self.length**3 / 3.0


@dataclass(frozen=True)
class Hub:
    """A hub (actuator rotor and housing) at a joint.

    Parameters
    ----------
    mass : float
        Hub mass, kg (>= 0). The mass of hub 1 sits on the fixed axis and does not enter the
        dynamics; it is kept for completeness.
    inertia : float
        Hub inertia about the joint axis, kg m^2 (>= 0).
    """

    mass: float
    inertia: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _physical("mass", _nonnegative("mass", self.mass)))
        object.__setattr__(self, "inertia", _physical("inertia", _nonnegative("inertia", self.inertia)))


@dataclass(frozen=True)
class Payload:
    """The payload at the tip of link 2: mass (kg, >= 0) and inertia (kg m^2, >= 0)."""

    mass: float
    inertia: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _physical("mass", _nonnegative("mass", self.mass)))
        object.__setattr__(self, "inertia", _physical("inertia", _nonnegative("inertia", self.inertia)))


def _pair(field_name: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ParameterError(field_name, value, "must be a pair [min, max]")
    lo = _number(f"{field_name}[0]", value[0]) if not _is_inf(value[0]) else float(value[0])
    hi = _number(f"{field_name}[1]", value[1]) if not _is_inf(value[1]) else float(value[1])
    if not lo < hi:
        raise ParameterError(field_name, list(value), "must have min < max")
    return (lo, hi)


def _is_inf(v: Any) -> bool:
    return isinstance(v, float) and math.isinf(v)


@dataclass(frozen=True)
class Limits:
    """Actuator and joint limits.

    Parameters
    ----------
    torque : tuple of float or None
        Torque limits (|u1|, |u2|), N m (> 0), or None for unlimited.
    theta1, theta2 : tuple of float
        Joint ranges [min, max], rad. The defaults leave joint 1 free and keep the elbow
        within [-pi, pi].
    """

    torque: tuple[float, float] | None = None
    theta1: tuple[float, float] = (-math.inf, math.inf)
    theta2: tuple[float, float] = (-math.pi, math.pi)

    def __post_init__(self) -> None:
        if self.torque is not None:
            t = self.torque
            if isinstance(t, (int, float)) and not isinstance(t, bool):
                t = (t, t)
            if not isinstance(t, (list, tuple)) or len(t) != 2:
                raise ParameterError("torque", t, "must be a pair [u1_max, u2_max] in N m")
            object.__setattr__(
                self, "torque", (_pos("torque[0]", t[0]), _pos("torque[1]", t[1]))
            )
        object.__setattr__(self, "theta1", _pair("theta1", self.theta1))
        object.__setattr__(self, "theta2", _pair("theta2", self.theta2))


_LINK_KEYS = {"length", "density", "mass", "com", "joint_inertia", "flexural_rigidity", "modes", "damping"}
_HUB_KEYS = {"mass", "inertia"}
_LIMIT_KEYS = {"torque", "theta1", "theta2"}
_TOP_KEYS = {"name", "description", "link1", "link2", "hub1", "hub2", "payload", "limits", "joint1", "joint2",
             "gravity", "actuator1", "actuator2"}


@dataclass(frozen=True)
class ArmParameters:
    """All physical parameters of the two-link arm (SI units).

    Parameters
    ----------
    link1, link2 : Link
        The two links, from the base outwards.
    hub1, hub2 : Hub
        Hub at joint 1 (on the base) and at joint 2 (carried by link 1).
    payload : Payload
        Payload at the tip of link 2.
    limits : Limits
        Torque and joint limits.
    name : str
        A label, shown in reports (plain text; it is escaped when typeset).
    description : str
        A longer description.
    joint1, joint2 : JointFriction
        Friction of each joint (:mod:`flexcontrol.model.loads`; default frictionless).
    gravity : tuple of float
        Gravity vector in the base frame, m/s^2 (default ``(0, 0)``: a horizontal arm).
    actuator1, actuator2 : Actuator
        Drive of each joint (:mod:`flexcontrol.model.actuators`; default an ideal torque source).
    """

    link1: Link
    link2: Link
    hub1: Hub
    hub2: Hub
    payload: Payload
    limits: Limits = field(default_factory=Limits)
    name: str = "custom"
    description: str = ""
    joint1: JointFriction = field(default_factory=JointFriction)
    joint2: JointFriction = field(default_factory=JointFriction)
    gravity: tuple[float, float] = (0.0, 0.0)
    actuator1: Actuator = field(default_factory=Actuator)
    actuator2: Actuator = field(default_factory=Actuator)

    def __post_init__(self) -> None:
        for nm, cls in (("link1", Link), ("link2", Link), ("hub1", Hub), ("hub2", Hub),
                        ("payload", Payload), ("limits", Limits), ("joint1", JointFriction),
                        ("joint2", JointFriction), ("actuator1", Actuator), ("actuator2", Actuator)):
            if not isinstance(getattr(self, nm), cls):
                raise ParameterError(nm, getattr(self, nm), f"must be a {cls.__name__}")
        if not isinstance(self.name, str):
            raise ParameterError("name", self.name, "must be a string")
        if not isinstance(self.description, str):
            raise ParameterError("description", self.description, "must be a string")
        object.__setattr__(self, "gravity", gravity_from(self.gravity))
        total = self.link1.mass + self.link2.mass
        if self.payload.mass > HEAVY_PAYLOAD_RATIO * total:
            warnings.warn(
                f"payload.mass = {self.payload.mass} kg is more than {HEAVY_PAYLOAD_RATIO:g} times "
                f"the total link mass ({total:g} kg); the assumed-mode model may be poor",
                FlexcontrolWarning,
                stacklevel=3,
            )

    # ----------------------------------------------------------------- derived quantities
    @property
    def links(self) -> tuple[Link, Link]:
        return (self.link1, self.link2)

    @property
    def n_modes(self) -> tuple[int, int]:
        """Modes per link."""
        return (self.link1.modes, self.link2.modes)

    def tip_loads(self, link: int) -> tuple[float, float]:
        """Tip mass (kg) and rotary inertia (kg m^2) seen by link ``link`` (1 or 2).

        Link 1 carries hub 2, link 2 and the payload lumped at joint 2; link 2 carries the
        payload. The drives' rotors are not counted (their inertia is added exactly, see
        :mod:`flexcontrol.model.actuators`).
        """
        if link == 1:
            l2 = self.link2
            m = self.hub2.mass + l2.mass + self.payload.mass
            j = self.hub2.inertia + l2.joint_inertia + self.payload.inertia + self.payload.mass * l2.length**2
            return m, j
        if link == 2:
            return self.payload.mass, self.payload.inertia
        raise ValueError(f"link must be 1 or 2 (got {link!r})")

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "ArmParameters":
        """Build from a mapping with the layout of a parameter file (see :meth:`to_toml`).

        Raises
        ------
        ParameterError
            On unknown, missing, mistyped or inconsistent entries.
        """
        if not isinstance(data, Mapping):
            raise ParameterError("parameters", data, "must be a table")
        _no_unknown("", data, _TOP_KEYS)
        for key in ("link1", "link2", "hub1", "hub2", "payload"):
            if key not in data:
                raise ParameterError(key, None, "is missing")
        link1 = _link_from(data["link1"], "link1")
        link2 = _link_from(data["link2"], "link2")
        hub1 = _hub_from(data["hub1"], "hub1", Hub)
        hub2 = _hub_from(data["hub2"], "hub2", Hub)
        payload = _hub_from(data["payload"], "payload", Payload)
        lim = data.get("limits", {})
        if not isinstance(lim, Mapping):
            raise ParameterError("limits", lim, "must be a table")
        _no_unknown("limits", lim, _LIMIT_KEYS)
        try:
            limits = Limits(**dict(lim))
        except ParameterError as err:
            raise _prefixed("limits", err) from None
        kwargs = {}
        for key in ("name", "description"):
            if key in data:
                if not isinstance(data[key], str):
                    raise ParameterError(key, data[key], "must be a string")
                kwargs[key] = data[key]
        return cls(link1=link1, link2=link2, hub1=hub1, hub2=hub2, payload=payload, limits=limits,
                   joint1=friction_from(data.get("joint1"), "joint1"),
                   joint2=friction_from(data.get("joint2"), "joint2"), gravity=gravity_from(data.get("gravity")),
                   actuator1=actuator_from(data.get("actuator1"), "actuator1"),
                   actuator2=actuator_from(data.get("actuator2"), "actuator2"), **kwargs)

    @classmethod
    def from_toml(cls, text: str, *, source: str = "parameters") -> "ArmParameters":
        """Parse a TOML parameter text. ``source`` names it in errors."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ParameterError(source, _first_line(str(err)), "is not valid TOML") from None
        return cls.from_dict(data)

    @classmethod
    def from_file(cls, path: str | Path) -> "ArmParameters":
        """Load a TOML parameter file (at most :data:`MAX_FILE_BYTES`)."""
        p = checks.regular_file("params", path, error=ParameterError)  # a pipe would block the read
        try:
            size = p.stat().st_size
            if size > MAX_FILE_BYTES:
                raise ParameterError("params", str(p), f"is {size} bytes, larger than a parameter file can be "
                                                        f"({MAX_FILE_BYTES} bytes)")
            raw = p.read_bytes()
        except OSError as err:
            raise ParameterError("params", str(p), f"cannot be read ({err.strerror})") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ParameterError("params", str(p), "is not UTF-8 text") from None
        return cls.from_toml(text, source=str(p))

    @classmethod
    def from_preset(cls, name: str = "deluca-siciliano-1991") -> "ArmParameters":
        """Load a built-in preset (see :data:`PRESETS`)."""
        if name not in PRESETS:
            raise ParameterError("preset", name, f"is not a known preset (known: {', '.join(PRESETS)})")
        text = resources.files("flexcontrol.model.presets").joinpath(f"{name}.toml").read_text("utf-8")
        return cls.from_toml(text, source=f"preset {name}")

    # ----------------------------------------------------------------- output
    def to_dict(self) -> dict[str, Any]:
        """The parameter-file mapping (round-trips through :meth:`from_dict`)."""
        out: dict[str, Any] = {"name": self.name}
        if self.description:
            out["description"] = self.description
        for key in ("link1", "link2"):
            lk: Link = getattr(self, key)
            out[key] = {"length": lk.length, "density": lk.density,
                        "flexural_rigidity": lk.flexural_rigidity, "modes": lk.modes,
                        "damping": list(lk.damping)}
        for key in ("hub1", "hub2", "payload"):
            h = getattr(self, key)
            out[key] = {"mass": h.mass, "inertia": h.inertia}
        lim: dict[str, Any] = {}
        if self.limits.torque is not None:
            lim["torque"] = list(self.limits.torque)
        for key in ("theta1", "theta2"):
            lo, hi = getattr(self.limits, key)
            if math.isfinite(lo) and math.isfinite(hi):
                lim[key] = [lo, hi]
        if lim:
            out["limits"] = lim
        for key in ("joint1", "joint2", "actuator1", "actuator2"):   # only what differs from the ideal arm
            if not getattr(self, key).ideal:
                out[key] = getattr(self, key).to_dict()
        if self.gravity != (0.0, 0.0):
            out["gravity"] = list(self.gravity)
        return out

    def to_toml(self) -> str:
        """A commented TOML parameter file (units in comments) that :meth:`from_toml` accepts."""
        lines = ["# flexcontrol arm parameters (SI units)", f"name = {_toml_str(self.name)}"]
        if self.description:
            lines.append(f"description = {_toml_str(self.description)}")
        titles = {"link1": "link 1 (from joint 1 to joint 2)", "link2": "link 2 (from joint 2 to the tip)"}
        for key in ("link1", "link2"):
            lk: Link = getattr(self, key)
            lines += ["", f"# {titles[key]}: uniform Euler-Bernoulli beam, clamped at its hub",
                      f"[{key}]",
                      f"length = {lk.length!r}  # m",
                      f"density = {lk.density!r}  # kg/m (or give mass = ... in kg)",
                      f"flexural_rigidity = {lk.flexural_rigidity!r}  # N m^2 (EI)",
                      f"modes = {lk.modes}  # assumed modes (2 for the explicit model)",
                      f"damping = [{', '.join(repr(z) for z in lk.damping)}]  # modal damping ratios",
                      f"# derived: mass = {lk.mass:.6g} kg, com = {lk.com:.6g} m, "
                      f"joint_inertia = {lk.joint_inertia:.6g} kg m^2"]
        names = {"hub1": "hub at joint 1 (its mass does not enter the dynamics)",
                 "hub2": "hub at joint 2, carried by link 1", "payload": "payload at the tip of link 2"}
        for key in ("hub1", "hub2", "payload"):
            h = getattr(self, key)
            lines += ["", f"# {names[key]}", f"[{key}]", f"mass = {h.mass!r}  # kg",
                      f"inertia = {h.inertia!r}  # kg m^2"]
        lines += ["", "[limits]"]
        if self.limits.torque is not None:
            lines.append(f"torque = [{self.limits.torque[0]!r}, {self.limits.torque[1]!r}]  # N m")
        else:
            lines.append("# torque = [u1_max, u2_max]  # N m (omitted: unlimited)")
        for key in ("theta1", "theta2"):
            lo, hi = getattr(self.limits, key)
            if math.isfinite(lo) and math.isfinite(hi):
                lines.append(f"{key} = [{lo!r}, {hi!r}]  # rad")
            else:
                lines.append(f"# {key} = [min, max]  # rad (omitted: unlimited)")
        return "\n".join(_loads_toml(self, lines) + actuator_toml(self)) + "\n"

    def digest(self) -> str:
        """SHA-256 of the canonical TOML text (for reproducibility footers)."""
        return hashlib.sha256(self.to_toml().encode()).hexdigest()


def _loads_toml(p: "ArmParameters", lines: list) -> list:
    """Friction and gravity lines of a parameter file, written only when not ideal (the ideal
    arm's file, and its digest, stay as they were)."""
    if p.gravity != (0.0, 0.0):
        # a top-level key must come before the first table: put it after the name lines
        at = 3 if p.description else 2
        lines = lines[:at] + [f"gravity = [{p.gravity[0]!r}, {p.gravity[1]!r}]  # m/s^2, base frame"] + lines[at:]
    for key in ("joint1", "joint2"):
        f: JointFriction = getattr(p, key)
        if not f.ideal:
            lines += ["", f"# friction of {key.replace('joint', 'joint ')} (smooth viscous + Coulomb + Stribeck law)",
                      f"[{key}]", f"viscous = {f.viscous!r}  # N m s/rad", f"coulomb = {f.coulomb!r}  # N m",
                      f"stiction = {f.stiction!r}  # N m", f"stribeck_velocity = {f.stribeck_velocity!r}  # rad/s",
                      f"smoothing_velocity = {f.smoothing_velocity!r}  # rad/s"]
    return lines


def _first_line(text: str) -> str:
    return text.strip().splitlines()[0] if text.strip() else text


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


#: Longest unknown key echoed in an error, characters (a longer one is shortened).
MAX_KEY_SHOWN = 60


def _no_unknown(prefix: str, data: Mapping[str, Any], allowed: set[str]) -> None:
    for key in data:
        if key not in allowed:
            name = str(key) if len(str(key)) <= MAX_KEY_SHOWN else str(key)[:MAX_KEY_SHOWN - 3] + "..."
            where = f"{prefix}.{name}" if prefix else name
            raise ParameterError(where, data[key], f"is not a known key (known: {', '.join(sorted(allowed))})")


def _link_from(data: Any, key: str) -> Link:
    if not isinstance(data, Mapping):
        raise ParameterError(key, data, "must be a table")
    _no_unknown(key, data, _LINK_KEYS)
    for req in ("length", "flexural_rigidity"):
        if req not in data:
            raise ParameterError(f"{key}.{req}", None, "is missing")
    if "density" not in data and "mass" not in data:
        raise ParameterError(f"{key}.density", None, "is missing (give density or mass)")
    try:
        length = _physical("length", _pos("length", data["length"]))  # bounded before any power of it
        if "density" in data:
            density = _physical("density", _pos("density", data["density"]))
            if "mass" in data:
                mass = _pos("mass", data["mass"])
                _consistent("mass", mass, density * length, "density * length")
        else:
            density = _pos("mass", data["mass"]) / length
        if "com" in data:
            com = _pos("com", data["com"])
            if com > length:
                raise ParameterError("com", data["com"], f"must lie within the link (<= length = {length:g} m)")
            _consistent("com", com, 0.5 * length, "length / 2 for a uniform beam")
        if "joint_inertia" in data:
            ji = _pos("joint_inertia", data["joint_inertia"])
            _consistent("joint_inertia", ji, density * length**3 / 3.0, "mass * length^2 / 3 for a uniform beam")
        return Link(length=length, density=density,
                    flexural_rigidity=data["flexural_rigidity"],
                    modes=data.get("modes", 2), damping=tuple(data["damping"]) if isinstance(data.get("damping"), list) else data.get("damping", ()))
    except ParameterError as err:
        raise _prefixed(key, err) from None


def _consistent(name: str, given: float, expected: float, what: str) -> None:
    if abs(given - expected) > CONSISTENCY_RTOL * abs(expected):
        raise ParameterError(name, given, f"is inconsistent with {what} = {expected:.6g}")


def _hub_from(data: Any, key: str, cls: type) -> Any:
    if not isinstance(data, Mapping):
        raise ParameterError(key, data, "must be a table")
    _no_unknown(key, data, _HUB_KEYS)
    for req in ("mass", "inertia"):
        if req not in data:
            raise ParameterError(f"{key}.{req}", None, "is missing")
    try:
        return cls(mass=data["mass"], inertia=data["inertia"])
    except ParameterError as err:
        raise _prefixed(key, err) from None


def with_modes(parameters, n: int):
    """Parameters with ``n`` modes per link; damping ratios are kept per mode, a new mode gets
    the ratio of the link's last one."""
    links = []
    for lk in parameters.links:
        z = tuple(lk.damping[:n]) + (lk.damping[-1],) * max(0, n - lk.modes)
        links.append(dataclasses.replace(lk, modes=n, damping=z))
    return dataclasses.replace(parameters, link1=links[0], link2=links[1])
