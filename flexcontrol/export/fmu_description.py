"""The ``modelDescription.xml`` of the arm's FMI 2.0 FMU.

Variables, in the order of their value references (see ``fmi2_arm.c``):

* continuous states ``q.theta1, q.theta2, q.delta11, ...`` (rad, m) and ``qd.theta1, ...``
  (rad/s, m/s), causality local, start values from the build (default: at rest, zero);
* their derivatives ``der(q.theta1), ...``;
* inputs ``tau1, tau2``: joint torques, N m, start 0;
* outputs ``theta1, theta2`` (rad), ``tip_x, tip_y`` (m, base frame), ``kappa1, kappa2`` (root
  curvatures ``w_i''(0)``, 1/m: what a root strain gauge reads, divided by its distance from the
  neutral axis) and ``w1, w2`` (tip deflections, m);
* parameters ``rtol, atol, max_deflection`` (Real) and ``integrator`` (1 DOP853, 2 RK4),
  ``rk4_substeps`` (Integer), used by the co-simulation interface.

Examples
--------
>>> from flexcontrol.export.fmu_description import arm_variables
>>> vs = arm_variables(["theta1", "theta2", "delta11", "delta21"], [0.0] * 8, rtol=1e-8, atol=1e-10,
...                    max_deflection=0.25)
>>> [v.name for v in vs if v.causality == "input"], [v.name for v in vs if v.derivative == 1]
(['tau1', 'tau2'], ['der(q.theta1)'])
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

__all__ = ["Variable", "arm_variables", "model_description", "OUTPUTS"]

#: Output names, units and descriptions, in value-reference order.
OUTPUTS = (
    ("theta1", "rad", "joint angle 1"),
    ("theta2", "rad", "joint angle 2 (relative to link 1's tip tangent)"),
    ("tip_x", "m", "tip position x, base frame"),
    ("tip_y", "m", "tip position y, base frame"),
    ("kappa1", "1/m", "root curvature w1''(0) of link 1 (root strain / distance from neutral axis)"),
    ("kappa2", "1/m", "root curvature w2''(0) of link 2 (root strain / distance from neutral axis)"),
    ("w1", "m", "tip deflection of link 1"),
    ("w2", "m", "tip deflection of link 2"),
)

# unit -> SI base-unit exponents
_UNITS = {
    "rad": {"rad": 1}, "m": {"m": 1}, "rad/s": {"rad": 1, "s": -1}, "m/s": {"m": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2}, "m/s2": {"m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2},
    "1/m": {"m": -1}, "1": {},
}
_RATE = {"rad": "rad/s", "m": "m/s"}
_ACC = {"rad": "rad/s2", "m": "m/s2"}


@dataclass(frozen=True)
class Variable:
    """One scalar variable of the model description (FMI 2.0 attributes)."""

    name: str
    vr: int
    kind: str  # "Real" or "Integer"
    causality: str
    variability: str
    description: str
    unit: str | None = None
    start: float | None = None
    initial: str | None = None
    derivative: int | None = None  # 1-based index of the state this is the derivative of


def arm_variables(state_names, x0, *, rtol: float, atol: float, max_deflection: float) -> list[Variable]:
    """All variables of the FMU, in ``ModelVariables`` order.

    Parameters
    ----------
    state_names : sequence of str
        Coordinate names (``theta1, theta2, delta11, ...``).
    x0 : sequence of float
        Start state (q, qd), rad, m, rad/s, m/s.
    rtol, atol, max_deflection : float
        Defaults of the co-simulation parameters (tolerances; deflection limit over length).
    """
    nq = len(state_names)
    nx = 2 * nq
    units = ["rad" if n.startswith("theta") else "m" for n in state_names]
    out: list[Variable] = []
    for i, n in enumerate(state_names):
        what = "joint angle" if units[i] == "rad" else "modal deflection"
        out.append(Variable(f"q.{n}", i, "Real", "local", "continuous", f"{what} {n}", units[i], float(x0[i]), "exact"))
    for i, n in enumerate(state_names):
        out.append(Variable(f"qd.{n}", nq + i, "Real", "local", "continuous", f"rate of {n}", _RATE[units[i]],
                            float(x0[nq + i]), "exact"))
    for i in range(nx):
        base = out[i]
        unit = _RATE[units[i]] if i < nq else _ACC[units[i - nq]]
        out.append(Variable(f"der({base.name})", nx + i, "Real", "local", "continuous",
                            f"time derivative of {base.name}", unit, derivative=i + 1))
    for j in (1, 2):
        out.append(Variable(f"tau{j}", 2 * nx + j - 1, "Real", "input", "continuous", f"joint torque {j}", "N.m", 0.0))
    vr = 2 * nx + 2
    for k, (n, unit, desc) in enumerate(OUTPUTS):
        out.append(Variable(n, vr + k, "Real", "output", "continuous", desc, unit, initial="calculated"))
    vr += len(OUTPUTS)
    out += [
        Variable("rtol", vr, "Real", "parameter", "fixed", "relative tolerance of DOP853 (co-simulation)", "1",
                 rtol, "exact"),
        Variable("atol", vr + 1, "Real", "parameter", "fixed", "absolute tolerance of DOP853 (co-simulation)", "1",
                 atol, "exact"),
        Variable("max_deflection", vr + 2, "Real", "parameter", "fixed",
                 "validity limit: tip deflection of each link over its length", "1", max_deflection, "exact"),
        Variable("integrator", 0, "Integer", "parameter", "fixed",
                 "co-simulation integrator: 1 DOP853 (adaptive), 2 RK4", start=1, initial="exact"),
        Variable("rk4_substeps", 1, "Integer", "parameter", "fixed", "RK4 steps per communication step", start=4,
                 initial="exact"),
    ]
    return out


def _scalar(v: Variable) -> str:
    attrs = f'name={quoteattr(v.name)} valueReference="{v.vr}" description={quoteattr(v.description)}'
    attrs += f' causality="{v.causality}" variability="{v.variability}"'
    if v.initial:
        attrs += f' initial="{v.initial}"'
    inner = []
    if v.unit and v.kind == "Real" and v.unit != "1":
        inner.append(f'unit="{v.unit}"')
    if v.derivative is not None:
        inner.append(f'derivative="{v.derivative}"')
    if v.start is not None:
        inner.append(f'start="{int(v.start)}"' if v.kind == "Integer" else f'start="{float(v.start)!r}"')
    if v.kind == "Integer" and v.name == "integrator":
        inner.append('min="1" max="2"')
    elif v.kind == "Integer":
        inner.append('min="1"')
    return f'    <ScalarVariable {attrs}>\n      <{v.kind} {" ".join(inner)}/>\n    </ScalarVariable>'


def _unit_definitions(variables) -> str:
    used = sorted({v.unit for v in variables if v.unit and v.unit != "1"})
    rows = []
    for u in used:
        base = " ".join(f'{k}="{e}"' for k, e in _UNITS[u].items())
        rows.append(f'    <Unit name="{u}"><BaseUnit {base}/></Unit>')
    return "  <UnitDefinitions>\n" + "\n".join(rows) + "\n  </UnitDefinitions>"


def model_description(variables, *, model_name: str, model_identifier: str, guid: str, description: str,
                      version: str, sources: tuple[str, ...], dependencies: dict | None = None,
                      stop_time: float = 1.0, tolerance: float = 1e-8) -> str:
    """The XML text of ``modelDescription.xml`` (FMI 2.0, model exchange and co-simulation).

    ``dependencies`` maps an output's or a state derivative's name to the 1-based
    ``ModelVariables`` indices of the states and inputs it depends on (its structural Jacobian);
    unknowns not in it are declared to depend on everything.
    """
    idx = {v.name: i + 1 for i, v in enumerate(variables)}
    deps = dependencies or {}
    name_of = {i: n for n, i in idx.items()}

    def unknown(i):
        d = deps.get(name_of[i])
        return f'      <Unknown index="{i}"/>' if d is None else \
            f'      <Unknown index="{i}" dependencies="{" ".join(str(k) for k in d)}"/>'

    outputs = [idx[v.name] for v in variables if v.causality == "output"]
    ders = [idx[v.name] for v in variables if v.derivative is not None]
    files = "".join(f'<File name="{s}"/>' for s in sources)
    src = f"\n    <SourceFiles>{files}</SourceFiles>\n  " if sources else ""
    common = (f'modelIdentifier="{model_identifier}" canGetAndSetFMUstate="true" canSerializeFMUstate="true" '
              f'canNotUseMemoryManagementFunctions="true"')
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(model_name)} guid="{guid}"',
        f'  description={quoteattr(description)} generationTool="flexcontrol {version}"',
        '  variableNamingConvention="structured" numberOfEventIndicators="0">',
        f'  <ModelExchange {common} completedIntegratorStepNotNeeded="false">{src}</ModelExchange>',
        f'  <CoSimulation {common} canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false"'
        f' maxOutputDerivativeOrder="0">{src}</CoSimulation>',
        _unit_definitions(variables),
        '  <LogCategories>',
        '    <Category name="logStatusError" description="errors, including model-invalid breakdowns"/>',
        '  </LogCategories>',
        f'  <DefaultExperiment startTime="0.0" stopTime="{stop_time!r}" tolerance="{tolerance!r}"/>',
        '  <ModelVariables>',
        *[_scalar(v) for v in variables],
        '  </ModelVariables>',
        '  <ModelStructure>',
        '    <Outputs>', *[unknown(i) for i in outputs], '    </Outputs>',
        '    <Derivatives>', *[unknown(i) for i in ders], '    </Derivatives>',
        '    <InitialUnknowns>', *[unknown(i) for i in sorted(outputs + ders)],
        '    </InitialUnknowns>',
        '  </ModelStructure>',
        '</fmiModelDescription>',
        '',
    ]
    return "\n".join(lines)
