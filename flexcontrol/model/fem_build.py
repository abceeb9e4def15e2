"""The Exudyn multibody system of the finite-element arm (built per run; Exudyn imported lazily).

Bodies and constraints, in the order of :class:`flexcontrol.model.fem_field.Layout`:

* hub 1: a planar rigid body (``ObjectRigidBody2D``, inertia ``hub1.inertia``) pinned to the
  ground at the shoulder (``ObjectJointRevolute2D``); the torque ``u1`` acts on it;
* link 1: ``N`` ``ObjectANCFCable2D`` elements; its root node is clamped to hub 1 (position and
  tangent angle, ``ObjectJointGeneric`` on x, y and the rotation about z);
* hub 2: a rigid body (``hub2.mass``, ``hub2.inertia``) pinned to link 1's tip node (joint 2,
  a revolute joint); link 2's root node is clamped to it, so that it turns with link 2's root
  as hub 2 does in the assumed-modes models (:mod:`flexcontrol.model.exact`); its mass, on the
  joint axis, moves with link 1's tip. The torque ``u2`` acts on hub 2 and ``-u2`` on link 1's
  tip node (a torque on a cable node turns its slope);
* link 2: ``N`` cable elements;
* the payload: a rigid body (``payload.mass``, ``payload.inertia``) clamped to link 2's tip.
* gravity (``parameters.gravity``): a mass-proportional load on every body with mass.

A rigid body's rotation is tied to a cable's tangent by a constraint whose roots repeat every
half turn; it needs inertia of its own to stay on its branch, so an inertia of zero is replaced
by :data:`MIN_INERTIA_FRACTION` of the adjacent link's joint inertia (a hub 2 or payload
without inertia changes the arm's frequencies by about that fraction).

Planar, no gravity. Joint 2's angle is hub 2's angle minus the angle of link 1's tip tangent:
from link 1's tip tangent to link 2's root tangent, the models' ``theta2``.
"""

from __future__ import annotations

from dataclasses import dataclass

from flexcontrol.errors import FlexcontrolError
from flexcontrol.model.fem_field import Layout

__all__ = ["System", "build_system", "MIN_INERTIA_FRACTION", "FEMUnavailableError", "require_exudyn"]

#: A rigid body's smallest inertia, as a fraction of the adjacent link's joint inertia.
MIN_INERTIA_FRACTION = 1e-6


@dataclass
class System:
    """A built Exudyn system: the container (kept alive), the system, the torque loads
    (on hub 1, on hub 2, on link 1's tip node) and the simulation settings."""

    container: object
    mbs: object
    loads: tuple[int, int, int]
    settings: object
    layout: Layout


class FEMUnavailableError(FlexcontrolError, ImportError):
    """The optional package exudyn, which the finite-element plant runs on, is not installed."""


_MISSING = "the finite-element plant needs the optional package exudyn (pip install 'flexcontrol[fem]')"


def require_exudyn() -> None:
    """Raise :class:`FEMUnavailableError` unless exudyn can be imported (without importing it)."""
    import importlib.util

    if importlib.util.find_spec("exudyn") is None:
        raise FEMUnavailableError(_MISSING)


def _exudyn():
    try:
        import exudyn
    except ImportError as err:  # pragma: no cover - the optional extra
        raise FEMUnavailableError(_MISSING) from err
    return exudyn


def build_system(plant) -> System:
    """Build the Exudyn system of ``plant`` (a :class:`~flexcontrol.model.fem.FEMPlant`), at
    rest in its reference configuration, with its integrator settings."""
    exu = _exudyn()
    from exudyn import itemInterface as ii

    p = plant.parameters
    lay = Layout(plant.elements, (p.link1.length, p.link2.length))
    container = exu.SystemContainer()
    mbs = container.AddSystem()
    ground = mbs.AddObject(ii.ObjectGround())
    m_ground = mbs.AddMarker(ii.MarkerBodyRigid(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
    nodes = {}

    bodies = []  # (object, mass) of every body, for gravity

    def rigid(name, x, mass, inertia):
        n = mbs.AddNode(ii.NodeRigidBody2D(referenceCoordinates=[x, 0.0, 0.0]))
        bodies.append((mbs.AddObject(ii.ObjectRigidBody2D(nodeNumber=n, mass=mass, inertia=inertia)), mass))
        nodes[name] = n
        return mbs.AddMarker(ii.MarkerNodeRigid(nodeNumber=n))

    def cable(name, x0, link, EA, damping):
        h = link.length / plant.elements
        ns = [mbs.AddNode(ii.NodePoint2DSlope1(referenceCoordinates=[x0 + j * h, 0.0, 1.0, 0.0]))
              for j in range(plant.elements + 1)]
        for a, b in zip(ns[:-1], ns[1:]):
            bodies.append((mbs.AddObject(ii.ObjectANCFCable2D(
                nodeNumbers=[a, b], length=h, massPerLength=link.density, bendingStiffness=link.flexural_rigidity,
                axialStiffness=EA, bendingDamping=damping * link.flexural_rigidity, axialDamping=damping * EA)),
                link.density * h))
        nodes[name] = ns[0]
        return (mbs.AddMarker(ii.MarkerNodeRigid(nodeNumber=ns[0])),
                mbs.AddMarker(ii.MarkerNodeRigid(nodeNumber=ns[-1])))

    def clamp(a, b):
        mbs.AddObject(ii.ObjectJointGeneric(markerNumbers=[a, b], constrainedAxes=[1, 1, 0, 0, 0, 1]))

    (EA1, EA2), (b1, b2) = plant.axial_rigidities, plant.stiffness_damping
    l1 = p.link1.length
    floor = [MIN_INERTIA_FRACTION * lk.joint_inertia for lk in p.links]
    m_hub1 = rigid("hub1", 0.0, p.hub1.mass, max(p.hub1.inertia, floor[0]))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[m_ground, m_hub1]))
    root1, tip1 = cable("link1", 0.0, p.link1, EA1, b1)
    clamp(m_hub1, root1)
    m_hub2 = rigid("hub2", l1, p.hub2.mass, max(p.hub2.inertia, floor[1]))
    mbs.AddObject(ii.ObjectJointRevolute2D(markerNumbers=[tip1, m_hub2]))
    root2, tip2 = cable("link2", l1, p.link2, EA2, b2)
    clamp(m_hub2, root2)
    m_payload = rigid("payload", l1 + p.link2.length, p.payload.mass, max(p.payload.inertia, floor[1]))
    clamp(tip2, m_payload)
    loads = tuple(mbs.AddLoad(ii.LoadTorqueVector(markerNumber=m, loadVector=[0.0, 0.0, 0.0]))
                  for m in (m_hub1, m_hub2, tip1))
    if p.gravity != (0.0, 0.0):  # the weight of every body with mass (cable elements, hubs, payload)
        for obj, mass in bodies:
            if mass > 0:
                mbs.AddLoad(ii.LoadMassProportional(markerNumber=mbs.AddMarker(ii.MarkerBodyMass(bodyNumber=obj)),
                                                    loadVector=[p.gravity[0], p.gravity[1], 0.0]))
    mbs.Assemble()
    _check_layout(mbs, nodes, lay)
    return System(container, mbs, loads, _settings(exu, plant), lay)


def _check_layout(mbs, nodes: dict, lay: Layout) -> None:
    want = {"hub1": lay.hub1, "link1": lay.cable(1), "hub2": lay.hub2, "link2": lay.cable(2),
            "payload": lay.payload}
    got = {k: int(mbs.GetNodeODE2Index(n)) for k, n in nodes.items()}
    if got != want or mbs.systemData.ODE2Size() != lay.size:
        raise FlexcontrolError(f"the Exudyn system's coordinate layout {got} (size {mbs.systemData.ODE2Size()}) "
                               f"is not the expected {want} (size {lay.size})")


def quiet_settings(exu):
    """Exudyn simulation settings that write no files and print nothing."""
    ss = exu.SimulationSettings()
    ss.solution.file.write = False
    ss.solution.sensors.active = False
    ss.show.computationTime = False
    ss.show.statistics = False
    ss.timeIntegration.verboseMode = 0
    ss.timeIntegration.verboseModeFile = 0
    return ss


def _settings(exu, plant):
    """Generalized-alpha (index 3) at fixed steps with Newton's method, no files, no console."""
    ss = quiet_settings(exu)
    ti = ss.timeIntegration
    ti.automaticStepSize = False
    ti.adaptiveStep = True  # a failed Newton iteration halves the step, down to the run's minimum step
    ti.generalizedAlpha.spectralRadius = plant.spectral_radius
    ti.generalizedAlpha.computeInitialAccelerations = True
    ti.newton.useModifiedNewton = True  # Jacobian kept while it converges (re-evaluated when it stalls)
    ti.newton.residualMode = 1  # converged when the increments are small (see FEMPlant.newton_tolerance)
    ti.newton.relativeTolerance = plant.newton_tolerance
    ti.newton.absoluteTolerance = plant.newton_tolerance
    ti.newton.maxIterations = 25
    ti.reuseConstantMassMatrix = True
    return ss
