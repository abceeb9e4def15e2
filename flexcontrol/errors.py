"""Exception and warning hierarchy of flexcontrol.

Every error raised for bad input names the field, the value and the reason in one line,
for example ``ParameterError: link1.flexural_rigidity must be > 0 (got -1.0)``.
"""

from __future__ import annotations

__all__ = [
    "FlexcontrolError",
    "ParameterError",
    "ModeSolveError",
    "ModelValidityError",
    "InputError",
    "CompileError",
    "FlexcontrolWarning",
    "StabilityWarning",
]


class FlexcontrolError(Exception):
    """Base class of all flexcontrol errors."""


class ParameterError(FlexcontrolError, ValueError):
    """A physical or numerical parameter is missing, malformed or inconsistent."""

    def __init__(self, field: str, value: object, reason: str):
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field} {reason} (got {value!r})")


class InputError(FlexcontrolError, ValueError):
    """A call argument (state, torque profile, option) is malformed."""

    def __init__(self, field: str, value: object, reason: str):
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field} {reason} (got {_short(value)})")


class CompileError(FlexcontrolError, RuntimeError):
    """Generated C code could not be compiled, or its compilation exceeded the time the user set
    (``FLEXCONTROL_COMPILE_TIMEOUT``): the run stops rather than continue on a different path."""


class ModeSolveError(FlexcontrolError, RuntimeError):
    """The clamped-mass eigenproblem could not bracket or refine a root."""


class ModelValidityError(FlexcontrolError, ValueError):
    """A state lies outside the region where the small-deflection model is valid."""


class FlexcontrolWarning(UserWarning):
    """A value is accepted but physically unusual (e.g. a very heavy payload)."""


class StabilityWarning(FlexcontrolWarning):
    """A designed loop is predicted unstable on its check plant (e.g. a tracker that destabilises
    the model with more modes than its design model): the result is returned, but it is not a
    controller to put on an arm."""


def _short(value: object, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
