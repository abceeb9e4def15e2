"""Finite-element references with prescribed joints: the spin-up beam (the reference of
:mod:`flexcontrol.model.spinup_beam`) and the arm's frequencies with its joints held.

The beam is ``N`` planar ANCF cable elements (``ObjectANCFCable2D``: geometrically exact
Euler-Bernoulli beams, axially elastic with ``EA`` = :attr:`SpinupBeam.axial_rigidity`) in
Exudyn, built like a link of the finite-element arm (:mod:`flexcontrol.model.fem_build`): its root
node is clamped (position and tangent angle, ``ObjectJointGeneric``) to a planar rigid hub. The
hub's motion is prescribed exactly: its position by two coordinate constraints to the ground and
its angle by a third whose offset is the prescribed ``theta(t)`` (a user function of time, with
its rate for the velocity level), so no spring or servo stands between the profile and the
beam. Exudyn's generalized-alpha integrator (index 3, spectral radius :data:`SPECTRAL_RADIUS`)
runs at a fixed step; the tip deflection in the rotating frame is the tip node's coordinate
perpendicular to the hub's x-axis, ``-sin(psi) x + cos(psi) y`` with the hub's angle ``psi``.

:func:`held_frequencies` locks both joints of the finite-element arm and solves its eigenproblem
at rest (the ``Omega = 0`` case of the steady-rotation analysis).

Exudyn is the optional extra ``fem``; without it the functions raise
:class:`~flexcontrol.model.fem_build.FEMUnavailableError`.

Examples
--------
>>> from flexcontrol.model.spinup_beam import SpinupBeam
>>> r = simulate_fem_spinup(SpinupBeam(), elements=4, duration=2.0)   # doctest: +SKIP
>>> r.status, r.model                                                  # doctest: +SKIP
('success', 'fem:4')
"""

from __future__ import annotations

import math

import numpy as np

from flexcontrol.checks import integer, positive
from flexcontrol.errors import InputError
from flexcontrol.model.fem_build import _exudyn
from flexcontrol.model.spinup_beam import SpinupBeam, SpinupResult

__all__ = ["simulate_fem_spinup", "held_frequencies", "SPECTRAL_RADIUS", "STEP", "NEWTON_TOLERANCE"]

#: Spectral radius of generalized-alpha at infinite frequency (< 1 for index-3 constraints).
SPECTRAL_RADIUS = 0.9
#: Default step, s: ``omega h = 0.03`` at the beam's second bending frequency (23.8 rad/s),
#: where the period error of generalized-alpha is below 1e-4; the first mode (3.8 rad/s) is
#: resolved six times finer.
STEP = 1.25e-3
#: Newton's increment tolerance (relative and absolute; coordinates in m), as the arm's.
NEWTON_TOLERANCE = 1e-9


def _build(exu, beam: SpinupBeam, elements: int):
    from exudyn import itemInterface as ii

    mbs_container = exu.SystemContainer()
    mbs = mbs_container.AddSystem()
    ground = mbs.AddNode(ii.NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
    hub = mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[0.0, 0.0, 0.0]))
    hub_inertia = 1e-3 * beam.density * beam.length**3 / 3.0
    mbs.AddObject(ii.ObjectRigidBody2D(nodeNumber=hub, mass=1e-3 * beam.density * beam.length, inertia=hub_inertia))
    m_ground = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))

    def angle(mbs_, t, item, offset):
        return float(beam.hub_angle(t))

    def rate(mbs_, t, item, offset):
        return float(beam.hub_rate(t))

    for k in range(3):
        m_hub = mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=hub, coordinate=k))
        extra = dict(offsetUserFunction=angle, offsetUserFunction_t=rate) if k == 2 else {}
        mbs.AddObject(ii.CoordinateConstraint(markerNumbers=[m_ground, m_hub], **extra))
    h = beam.length / elements
    nodes = [mbs.AddNode(ii.NodePoint2DSlope1(referenceCoordinates=[j * h, 0.0, 1.0, 0.0]))
             for j in range(elements + 1)]
    for a, b in zip(nodes[:-1], nodes[1:]):
        mbs.AddObject(ii.ObjectANCFCable2D(nodeNumbers=[a, b], length=h, massPerLength=beam.density,
                                           bendingStiffness=beam.flexural_rigidity, axialStiffness=beam.axial_rigidity))
    mbs.AddObject(ii.ObjectJointGeneric(markerNumbers=[mbs.AddMarker(ii.MarkerNodeRigid(nodeNumber=hub)),
                                                       mbs.AddMarker(ii.MarkerNodeRigid(nodeNumber=nodes[0]))],
                                        constrainedAxes=[1, 1, 0, 0, 0, 1]))
    mbs.Assemble()
    return mbs_container, mbs, hub, nodes[-1]


def _settings(exu, duration: float, step: float):
    from flexcontrol.model.fem_build import quiet_settings

    ss = quiet_settings(exu)
    ti = ss.timeIntegration
    ti.startTime, ti.endTime = 0.0, duration
    ti.numberOfSteps = max(1, math.ceil(duration / step - 1e-9))
    ti.automaticStepSize = False
    ti.adaptiveStep = True  # a failed Newton iteration halves the step
    ti.minimumStepSize = step / 64
    ti.generalizedAlpha.spectralRadius = SPECTRAL_RADIUS
    ti.generalizedAlpha.computeInitialAccelerations = True
    ti.newton.useModifiedNewton = True
    ti.newton.residualMode = 1  # converged when the increments are small
    ti.newton.relativeTolerance = NEWTON_TOLERANCE
    ti.newton.absoluteTolerance = NEWTON_TOLERANCE
    ti.newton.maxIterations = 25
    ti.reuseConstantMassMatrix = True
    return ss


def simulate_fem_spinup(beam: SpinupBeam | None = None, *, elements: int = 8, duration: float = 20.0,
                        samples_per_second: float = 20.0, step: float = STEP) -> SpinupResult:
    """The finite-element spin-up beam from rest (straight) over ``duration``.

    Parameters
    ----------
    beam : SpinupBeam, optional
        Default :class:`~flexcontrol.model.spinup_beam.SpinupBeam` (Kane, Ryan & Banerjee's).
    elements : int
        ANCF cable elements, 1 to 64.
    duration : float
        Simulated time, s.
    samples_per_second : float
        Output samples per second (a divisor of the integration steps is not required: each
        sample interval is integrated at the largest step <= ``step`` that divides it).
    step : float
        Integration step, s.

    Returns
    -------
    SpinupResult
        Model ``"fem:N"``; status ``"diverged"`` when ``|w(L)| > L``, ``"solver-failed"`` when
        Newton's method fails below the minimum step (the samples before it kept).

    Raises
    ------
    FEMUnavailableError
        Without the optional package exudyn.
    """
    exu = _exudyn()
    beam = SpinupBeam() if beam is None else beam
    if not isinstance(beam, SpinupBeam):
        raise InputError("beam", type(beam).__name__, "must be a SpinupBeam")
    elements = integer("elements", elements, low=1, high=64)
    duration, step = positive("duration", duration), positive("step", step)
    container, mbs, hub, tip = _build(exu, beam, elements)
    ss = _settings(exu, duration, step)
    solver = exu.MainSolverImplicitSecondOrder()
    name = f"fem:{elements}"
    grid = np.linspace(0.0, duration, max(2, int(round(duration * samples_per_second)) + 1))
    w = np.zeros(len(grid))
    if not solver.InitializeSolver(mbs, ss):
        return SpinupResult(grid[:1], w[:1], "solver-failed", "the solver could not initialise at t = 0 s", name)
    it = solver.it
    for k in range(1, len(grid)):
        m = max(1, math.ceil((grid[k] - grid[k - 1]) / step - 1e-9))
        it.endTime, it.currentStepSize = float(grid[k]), (grid[k] - grid[k - 1]) / m
        it.maxStepSize = it.currentStepSize
        try:
            ok = solver.SolveSteps(mbs, ss)
        except Exception as err:  # Exudyn raises on a diverged Newton iteration
            ok, why = False, f"{type(err).__name__}: {err}"
        else:
            why = solver.GetErrorString()
        if not ok or it.currentTime < grid[k] - 1e-9 * max(1.0, grid[k]):
            why = " ".join(str(why).split())[:160] or "no convergence"
            return SpinupResult(grid[:k], w[:k], "solver-failed",
                                f"Newton's method failed at t = {float(it.currentTime):.6g} s ({why})", name)
        psi = float(mbs.GetNodeOutput(hub, exu.OutputVariableType.Rotation)[2])
        x, y = mbs.GetNodeOutput(tip, exu.OutputVariableType.Position)[:2]
        w[k] = -math.sin(psi) * x + math.cos(psi) * y
        if abs(w[k]) > beam.length:
            return SpinupResult(grid[:k + 1], w[:k + 1], "diverged", f"the tip deflection exceeded the beam length "
                                                                     f"{beam.length:g} m at t = {grid[k]:.4g} s", name)
    return SpinupResult(grid, w, "success", f"reached t = {duration:.6g} s", name)


def held_frequencies(plant, count: int = 3) -> np.ndarray:
    """The lowest ``count`` natural frequencies of the finite-element arm at rest, straight, with
    both joints held (the Omega = 0 case of
    :func:`flexcontrol.linear.rotation.rotating_frequencies`), Hz.

    The arm of :func:`flexcontrol.model.fem_build.build_system` with two more constraints: hub 1's
    angle tied to the ground and hub 2's to link 1's tip tangent; then Exudyn's constrained
    eigenproblem at the reference configuration.

    Parameters
    ----------
    plant : FEMPlant
        The finite-element arm (:func:`flexcontrol.model.fem.fem_plant`).
    count : int
        Number of frequencies, 1 to ``2 plant.elements``.

    Returns
    -------
    ndarray, shape (count,)
    """
    _exudyn()       # FEMUnavailableError without the optional extra
    from exudyn import itemInterface as ii

    from flexcontrol.model.fem_build import build_system

    count = integer("count", count, low=1, high=2 * plant.elements)
    sys_ = build_system(plant)
    mbs, lay = sys_.mbs, sys_.layout
    node_at = {int(mbs.GetNodeODE2Index(n)): n for n in range(mbs.systemData.NumberOfNodes())
               if mbs.GetNodeODE2Index(n) >= 0}
    hub1, hub2, tip1 = node_at[lay.hub1], node_at[lay.hub2], node_at[lay.tip(1)]
    ground = mbs.AddNode(ii.NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
    mbs.AddObject(ii.CoordinateConstraint(markerNumbers=[
        mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0)),
        mbs.AddMarker(ii.MarkerNodeCoordinate(nodeNumber=hub1, coordinate=2))]))
    mbs.AddObject(ii.ObjectJointGeneric(markerNumbers=[mbs.AddMarker(ii.MarkerNodeRigid(nodeNumber=tip1)),
                                                       mbs.AddMarker(ii.MarkerNodeRigid(nodeNumber=hub2))],
                                        constrainedAxes=[0, 0, 0, 0, 0, 1]))
    mbs.Assemble()
    freq, _ = mbs.ComputeODE2Eigenvalues(sys_.settings, convert2Frequencies=True)
    return np.sort(np.abs(np.asarray(freq, dtype=float)))[:count]
