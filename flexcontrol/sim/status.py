"""Run statuses: one enum for the simulator's results and the compiled driver's status codes.

:class:`RunStatus` is the status of a simulated run as results files store it (string values);
:class:`DriverCode` the integer codes of the compiled driver (``driver.c``, also inside the
exported FMU), each with the run status it ends in (:data:`OUTCOME`). The driver's C enum is
generated from :class:`DriverCode` (:func:`c_enum`, substituted for the marker
:data:`C_MARKER` in the C source by :func:`with_status_enum`), so the two cannot drift apart.

Examples
--------
>>> RunStatus.MODEL_INVALID.value, RunStatus("joint-limit") is RunStatus.JOINT_LIMIT
('model-invalid', True)
>>> OUTCOME[DriverCode.NOT_PD][0].value
'model-invalid'
>>> c_enum().splitlines()[0]
'enum {'
"""

from __future__ import annotations

import enum

__all__ = ["RunStatus", "DriverCode", "OUTCOME", "C_MARKER", "c_enum", "with_status_enum", "defect_code"]


class RunStatus(str, enum.Enum):
    """Status of a simulated run (``Trajectory.status``), as stored in results files."""

    SUCCESS = "success"
    DIVERGED = "diverged"
    MODEL_INVALID = "model-invalid"
    MAX_STEPS = "max-steps"
    STEP_SIZE = "step-size"
    MODEL_ERROR = "model-error"
    CONTROLLER_ERROR = "controller-error"
    JOINT_LIMIT = "joint-limit"

    def __str__(self) -> str:
        return self.value


class DriverCode(enum.IntEnum):
    """Status codes of the compiled driver (``FC_<NAME>`` in C)."""

    OK = 0
    NONFINITE = 1
    DEFLECTION = 2
    MAXSTEPS = 3
    STEPSIZE = 4
    MODEL_ERROR = 5
    NOT_PD = 6
    BAD_TORQUE = 7
    JOINT_LIMIT = 8
    RK4_STEP = 9


#: Driver code -> (run status, description).
OUTCOME = {
    DriverCode.OK: (RunStatus.SUCCESS, "integration finished"),
    DriverCode.NONFINITE: (RunStatus.DIVERGED, "state became non-finite"),
    DriverCode.DEFLECTION: (RunStatus.MODEL_INVALID, "tip deflection left the declared range"),
    DriverCode.MAXSTEPS: (RunStatus.MAX_STEPS, "maximum number of steps reached"),
    DriverCode.STEPSIZE: (RunStatus.STEP_SIZE, "step size fell below the minimum"),
    DriverCode.MODEL_ERROR: (RunStatus.MODEL_ERROR, "model evaluation failed"),
    DriverCode.NOT_PD: (RunStatus.MODEL_INVALID, "B(q) is no longer positive definite"),
    DriverCode.BAD_TORQUE: (RunStatus.CONTROLLER_ERROR, "torque became non-finite"),
    DriverCode.JOINT_LIMIT: (RunStatus.JOINT_LIMIT, "a joint angle left its declared range"),
    DriverCode.RK4_STEP: (RunStatus.STEP_SIZE, "the fixed RK4 step is too large for the motion (its state failed "
                                               "the checks; an adaptive step integrates it)"),
}

#: The line of the C sources that :func:`with_status_enum` replaces with :func:`c_enum`.
C_MARKER = "/* @FC_STATUS_ENUM@ (generated from flexcontrol.sim.status.DriverCode) */"


def c_enum() -> str:
    """The C enum of :class:`DriverCode` (``FC_OK = 0``, ...), each with its run status as a comment."""
    rows = [f"  FC_{c.name} = {int(c)},  /* {OUTCOME[c][0].value}: {OUTCOME[c][1][:60]} */" for c in DriverCode]
    return "enum {\n" + "\n".join(rows) + "\n};"


def with_status_enum(source: str) -> str:
    """``source`` with :data:`C_MARKER` replaced by :func:`c_enum` (the marker must be there once)."""
    if source.count(C_MARKER) != 1:
        raise ValueError("C source without exactly one status-enum marker")
    return source.replace(C_MARKER, c_enum())


#: The driver code of each defect of :func:`flexcontrol.model.validity.state_defect`.
_DEFECT_CODES = {"non-finite": DriverCode.NONFINITE, "joint-limit": DriverCode.JOINT_LIMIT,
                 "deflection": DriverCode.DEFLECTION, "not-definite": DriverCode.NOT_PD}


def defect_code(defect) -> int:
    """The :class:`DriverCode` (as an int) of a defect from
    :func:`~flexcontrol.model.validity.state_defect` (0 for None)."""
    return 0 if defect is None else int(_DEFECT_CODES[defect[0]])
