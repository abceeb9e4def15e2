"""The finite-element arm: geometrically exact ANCF cable elements (Exudyn) as a plant.

``fem_plant(arm, n)`` (``plant_from_spec(arm, "fem:N")``) describes the arm of ``arm.parameters``
as a multibody system of Exudyn (optional extra ``fem``): each link is ``n`` planar ANCF cable
elements (``ObjectANCFCable2D``: Euler-Bernoulli beams with the exact kinematics of large
rotations and deflections), clamped to planar rigid hubs (see
:mod:`flexcontrol.model.fem_build`). It is a plant for :func:`flexcontrol.simulate`, which runs it
under any controller with the calling convention of an :class:`~flexcontrol.model.arm.Arm`.

Modelling choices
-----------------
* **Inextensible in effect.** The cables need an axial stiffness; ``EA`` of each link is chosen
  so that its first axial frequency, carrying the masses beyond it (link 1: hub 2, link 2 and
  the payload; link 2: the payload) plus a third of its own, is :data:`AXIAL_FREQUENCY_RATIO`
  (10) times the highest bending frequency of the view (the exact model with ``view_modes``
  modes per link, joints free, at rest): then the axial compliance is 1 % of the bending
  compliance at that frequency and negligible below, while the stiffness ratio
  ``EA l^2 / EI`` stays moderate for Newton's method and the elements' membrane locking
  (on the benchmark arm: 2.7e7 N for link 1, 2.9e6 N for link 2; 1.05 kHz axial modes).
* **Structural damping.** Stiffness-proportional (``D = beta K`` element by element, on bending
  and stretching) with ``beta_i = 2 zeta_i1 / omega_i1``: the first clamped-mass mode of each link
  gets its damping ratio ``zeta_i1`` (``link.damping[0]``), higher modes proportionally more
  (``zeta_ij = zeta_i1 omega_ij / omega_i1``). Zero damping ratios (the preset) give no damping.
* **Integration.** Exudyn's implicit generalized-alpha (index 3 constraints, modified Newton) at
  spectral radius :data:`SPECTRAL_RADIUS` (0.9: Exudyn needs < 1 for index-3 constraints) and a
  fixed step (:meth:`FEMPlant.time_step`: the largest with ``omega h <= 0.25`` at the larger of
  the view's highest mode and the Nyquist frequency of the torque's samples, 80 us at 1 kHz;
  there a mode's period is 0.5 % short and its numerical damping ratio below 1e-5; only modes
  far above are damped, by at most a few per cent per period). The torque is held over each
  sample; each sample is one Exudyn solve from the state the last one left, restarted with the
  accelerations of the new torque (generalized-alpha's algorithmic accelerations would
  otherwise mix the old and the new torque, an error proportional to the step at every jump).
  A Newton iteration that does not converge halves the step, and a sample whose solution puts
  a clamp half a turn off (the constraint tying a body to a cable tangent holds there too) is
  redone at a quarter of the step, down to ``min_step``; below it the run ends with status
  ``"fem-step-failed"``, the message naming the time and the torque then applied (a loop that
  diverges usually ends so).

Controllers
-----------
The arm has all the modes its elements resolve and, in the preset, no damping: a sampled loop
with rate feedback that is stable on a model with a few modes per link may destabilise the
higher ones (spillover). The default LQR at 1 kHz does on fem:4 (its linearised sampled loop
grows at about 200 1/s, as on the exact model with 5 to 8 modes per link); 0.1 % damping,
stiffness-proportional here, stabilises it.

Coordinates
-----------
A run returns ``q``, ``qd`` in the coordinates of the **view**, ``FEMPlant.view``: the exact
model with ``view_modes`` (default 3) clamped-mass modes per link, so that ``q = (theta1,
theta2, delta_1.., delta_2..)`` as for an Arm; the deflections are the finite-element deflection
field projected onto those modes (the projection of :func:`flexcontrol.model.plant.state_map`,
see :class:`~flexcontrol.model.fem_field.Projector`). ``tip`` is the finite-element end effector
and ``energy`` its own (kinetic plus elastic). The plant answers ``nq``, ``state_names``,
``modes``, ``tip_position(q)``, ``tip_deflections(q)`` ... for those coordinates by passing them to
the view. A controller sees the state in its own design model's coordinates
(:meth:`FEMPlant.design_state`).

Examples
--------
>>> from flexcontrol import Arm
>>> fem = fem_plant(Arm.from_preset(), 4)
>>> fem.spec, fem.nq, fem.view.model
('fem:4', 8, 'exact')
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from flexcontrol.checks import finite_vector, integer, positive
from flexcontrol.errors import InputError
from flexcontrol.model.arm import Arm
from flexcontrol.model.fem_field import Layout, Projector, initial_coordinates
from flexcontrol.model.parameters import MAX_MODES, ArmParameters, with_modes

__all__ = ["FEMPlant", "fem_plant", "FEM_MAX_ELEMENTS", "AXIAL_FREQUENCY_RATIO", "SPECTRAL_RADIUS", "STEP_RESOLUTION"]

#: Most finite-element cable elements per link of a ``fem:N`` plant.
FEM_MAX_ELEMENTS = 64

#: First axial frequency of each link over the view's highest bending frequency.
AXIAL_FREQUENCY_RATIO = 10.0
#: Spectral radius at infinite frequency of the generalized-alpha integrator.
SPECTRAL_RADIUS = 0.99
#: Default step: omega h at the highest frequency resolved (period error (omega h)^2 / 12).
STEP_RESOLUTION = 0.25
#: Default smallest step a failed Newton iteration may reduce to, as a fraction of the step.
MIN_STEP_FRACTION = 1.0 / 64


@dataclass(frozen=True, eq=False)
class FEMPlant:
    """The finite-element arm (see the module docstring): a validated, immutable description;
    the Exudyn system is built for each run. Without exudyn installed it cannot be made
    (:class:`~flexcontrol.model.fem_build.FEMUnavailableError`, an ImportError).

    Parameters
    ----------
    parameters : ArmParameters
        The arm.
    elements : int
        Cable elements per link (1 to ``FEM_MAX_ELEMENTS``).
    view_modes : int
        Clamped-mass modes per link of the view the results are expressed in (1 to MAX_MODES).
    step : float, optional
        Largest integrator step, s (default: :meth:`time_step`'s rule); each sample interval is
        cut into the fewest equal steps no longer than it.
    min_step : float, optional
        Smallest step after reductions, s (default the step / 64); a Newton iteration that fails
        at it ends the run with status ``"fem-step-failed"``.
    spectral_radius : float
        Generalized-alpha spectral radius at infinity, 0 < rho <= 1.
    axial_rigidity : (float, float), optional
        EA of the links, N (``axial_rigidities``; default: the rule of the module docstring).
    newton_tolerance : float
        Tolerance of the (modified: Jacobian kept while it converges) Newton iteration on its
        increments, relative and absolute: the residual of the stiff cables cannot be driven
        below round-off, which grows with ``EA`` and the element count, while the increments
        can. At 1e-9 the results equal those of full Newton iterations to 1e-7 of the motion.
    """

    parameters: ArmParameters
    elements: int
    view_modes: int = 3
    step: float | None = None
    min_step: float | None = None
    spectral_radius: float = SPECTRAL_RADIUS
    axial_rigidity: tuple[float, float] | None = None
    newton_tolerance: float = 1e-9

    def __post_init__(self):
        from flexcontrol.model.fem_build import require_exudyn

        require_exudyn()
        if not isinstance(self.parameters, ArmParameters):
            raise InputError("parameters", type(self.parameters).__name__, "must be an ArmParameters")
        for key in ("joint1", "joint2"):
            if not getattr(self.parameters, key).ideal:
                raise InputError(f"parameters.{key}", "friction", "is not modelled by the finite-element arm (its "
                                 "joints are ideal); simulate friction on an exact:N plant")
        for key in ("actuator1", "actuator2"):   # a current limit is the simulator's torque limit: allowed
            a = getattr(self.parameters, key)
            if a.rotor_inertia != 0.0 or a.current_bandwidth is not None:
                raise InputError(f"parameters.{key}", "rotor inertia or current loop", "is not modelled by the "
                                 "finite-element arm (its joints are ideal torque sources); use an exact:N plant")
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen dataclass
        set_("elements", integer("elements", self.elements, low=1, high=FEM_MAX_ELEMENTS))
        set_("view_modes", integer("view_modes", self.view_modes, low=1, high=MAX_MODES))
        rho = positive("spectral_radius", self.spectral_radius)
        if rho > 1.0:
            raise InputError("spectral_radius", self.spectral_radius, "must be in (0, 1]")
        set_("spectral_radius", rho)
        set_("newton_tolerance", positive("newton_tolerance", self.newton_tolerance))
        if self.axial_rigidity is not None:
            ea = finite_vector("axial_rigidity", self.axial_rigidity, 2)
            if np.any(ea <= 0):
                raise InputError("axial_rigidity", self.axial_rigidity, "must be two stiffnesses > 0 in N")
            set_("axial_rigidity", (float(ea[0]), float(ea[1])))
        if self.step is not None:
            set_("step", positive("step", self.step))
        if self.min_step is not None:
            set_("min_step", positive("min_step", self.min_step))
            if self.step is not None and self.min_step > self.step:
                raise InputError("min_step", self.min_step, f"must not exceed the step ({self.step:g} s)")

    def time_step(self, sample_interval: float) -> float:
        """The integrator's step for a torque held over ``sample_interval`` (s), s.

        ``step`` if given; else the largest with ``omega h <=`` :data:`STEP_RESOLUTION` at the
        larger of the view's highest natural frequency and the Nyquist frequency of the torque's
        samples, ``1 / (2 sample_interval)``: the held torque excites every mode up to there
        (and, aliased, beyond), and a sampled loop closes through them, so they are resolved
        whether or not the view models them.
        """
        if self.step is not None:
            return self.step
        f = max(self.view.highest_frequency_hz, 0.5 / positive("sample_interval", sample_interval))
        return STEP_RESOLUTION / (2 * math.pi * f)

    def minimum_step(self, step: float) -> float:
        """The smallest step after reductions from ``step``, s: ``min_step``, or ``step / 64``."""
        return step * MIN_STEP_FRACTION if self.min_step is None else min(self.min_step, step)

    @cached_property
    def axial_rigidities(self) -> tuple[float, float]:
        """EA per link, N: ``axial_rigidity``, or the first axial frequency AXIAL_FREQUENCY_RATIO times the view's highest
        bending frequency: first axial frequency AXIAL_FREQUENCY_RATIO times the view's highest
        bending frequency, with the axially carried mass lumped at the tip plus a third of the
        link's (the Rayleigh estimate of a bar with a tip mass)."""
        if self.axial_rigidity is not None:
            return self.axial_rigidity
        p = self.parameters
        w = 2 * math.pi * AXIAL_FREQUENCY_RATIO * self.view.highest_frequency_hz
        carried = (p.hub2.mass + p.link2.mass + p.payload.mass, p.payload.mass)
        return tuple(float(w**2 * lk.length * (m + lk.mass / 3.0)) for lk, m in zip(p.links, carried))

    # ------------------------------------------------------------------ derived
    @property
    def spec(self) -> str:
        """The plant specification, ``"fem:N"``."""
        return f"fem:{self.elements}"

    @cached_property
    def view(self) -> Arm:
        """The exact model with ``view_modes`` modes per link: the coordinates of the results."""
        return Arm(with_modes(self.parameters, self.view_modes), model="exact")

    @cached_property
    def layout(self) -> Layout:
        return Layout(self.elements, self.lengths)

    @property
    def elastic_stiffness(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((EA1, EI1), (EA2, EI2)), N and N m^2."""
        return tuple((ea, lk.flexural_rigidity) for ea, lk in zip(self.axial_rigidities, self.parameters.links))

    @cached_property
    def stiffness_damping(self) -> tuple[float, float]:
        """Stiffness-proportional damping factor per link, ``beta = 2 zeta_1 / omega_1``, s."""
        return tuple(2.0 * lk.damping[0] / float(md.omega[0]) for lk, md in zip(self.parameters.links, self.view.modes))

    # ------------------------------------------------------------------ the view's coordinates
    @property
    def model(self) -> str:
        return "fem"

    @property
    def nq(self) -> int:
        """Coordinates of the view (results, initial states)."""
        return self.view.nq

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.view.state_names

    @property
    def modes(self):
        """The view's clamped-mass modes."""
        return self.view.modes

    @property
    def lengths(self) -> tuple[float, float]:
        return (self.parameters.link1.length, self.parameters.link2.length)

    @property
    def highest_frequency_hz(self) -> float:
        """The view's highest natural frequency (joints free, at rest), Hz."""
        return self.view.highest_frequency_hz

    def rest_state(self, theta=(0.0, 0.0)) -> np.ndarray:
        return self.view.rest_state(theta)

    def tip_position(self, q):
        """Tip position of view coordinates ``q`` (the view's kinematics), m."""
        return self.view.tip_position(q)

    def tip_deflections(self, q):
        """Tip deflections of view coordinates ``q``, m."""
        return self.view.tip_deflections(q)

    def joint2_position(self, q):
        return self.view.joint2_position(q)

    def link_points(self, q, n_points: int = 41):
        return self.view.link_points(q, n_points)

    # ------------------------------------------------------------------ states
    def initial_state(self, q0, qd0=None) -> np.ndarray:
        """The FEM state (ODE2 coordinates, rates) of view coordinates ``q0``, ``qd0``.

        The links take the deflected shapes at the nodes, foreshortened so that they keep their
        length (:func:`~flexcontrol.model.fem_field.initial_coordinates`).
        """
        q = finite_vector("q0", q0, self.nq)
        qd = np.zeros(self.nq) if qd0 is None else finite_vector("qd0", qd0, self.nq)
        disp, vel = initial_coordinates(self.layout, self.view.modes, q, qd)
        return np.concatenate([disp, vel])

    def design_state(self, design_arm: Arm, fem_state) -> np.ndarray:
        """The FEM state in the coordinates of an assumed-modes arm: ``x_design``.

        Parameters
        ----------
        design_arm : Arm
            The design model (same link lengths and densities; its own modes and tip loads).
        fem_state : array_like, shape (2 layout.size,)
            ODE2 coordinates (displacements from the straight reference configuration) and rates.

        Returns
        -------
        ndarray, shape (2 design_arm.nq,)
            Joint angles from the hubs; each link's deflection field and its rate projected onto
            the design model's modes with the kinetic-energy inner product.
        """
        return self._projector(design_arm)(self._check_state(fem_state))

    def view_state(self, fem_state) -> np.ndarray:
        """The FEM state in the view's coordinates, shape (2 nq,)."""
        return self.design_state(self.view, fem_state)

    def _check_state(self, fem_state) -> np.ndarray:
        return finite_vector("fem_state", fem_state, 2 * self.layout.size)

    def _projector(self, design_arm: Arm) -> Projector:
        if not isinstance(design_arm, Arm):
            raise InputError("design_arm", type(design_arm).__name__, "must be an Arm")
        for i, (md, lk) in enumerate(zip(design_arm.modes, self.parameters.links), start=1):
            if not (math.isclose(md.length, lk.length) and math.isclose(md.density, lk.density)):
                raise InputError(f"design_arm.link{i}", (md.length, md.density),
                                 f"must have the plant's length and density {(lk.length, lk.density)}")
        return Projector(self.layout, design_arm.modes)

    # ------------------------------------------------------------------ analysis and runs
    def rest_frequencies(self, theta=(0.0, 0.0), count: int = 4) -> np.ndarray:
        """The lowest ``count`` natural frequencies of the arm linearised at rest at joint angles
        ``theta`` (rad) with free joints, Hz: Exudyn's constrained eigenproblem (the two
        rigid-body modes of the free joints left out).

        Examples
        --------
        >>> from flexcontrol import Arm
        >>> f = fem_plant(Arm.from_preset(), 4).rest_frequencies(count=2)
        >>> [round(float(v), 2) for v in f]
        [1.42, 2.65]
        """
        import exudyn as exu

        from flexcontrol.model.fem_build import build_system

        count = integer("count", count, low=1, high=2 * self.elements)
        q0 = self.view.rest_state(theta)[:self.nq]
        sys = build_system(self)
        disp, vel = initial_coordinates(self.layout, self.view.modes, q0, np.zeros(self.nq))
        sys.mbs.systemData.SetODE2Coordinates(disp.tolist(), configuration=exu.ConfigurationType.Initial)
        sys.mbs.systemData.SetODE2Coordinates_t(vel.tolist(), configuration=exu.ConfigurationType.Initial)
        freq, _ = sys.mbs.ComputeODE2Eigenvalues(sys.settings, convert2Frequencies=True)
        freq = np.sort(np.abs(np.asarray(freq, dtype=float)))
        return freq[2:2 + count]

    def run(self, grid, x0, **options):
        """Integrate on the sample grid (see :func:`flexcontrol.model.fem_run.run`);
        :func:`flexcontrol.simulate` calls it and returns a Trajectory."""
        from flexcontrol.model.fem_run import run

        return run(self, np.asarray(grid, dtype=float), self._check_state(x0), **options)

    def __repr__(self) -> str:
        step = "by rule" if self.step is None else f"{self.step:.3g} s"
        return (f"FEMPlant({self.parameters.name!r}, {self.spec}, view exact {self.view_modes}+{self.view_modes} "
                f"modes, step {step})")


def fem_plant(arm: Arm, n: int, **options) -> FEMPlant:
    """The finite-element arm of ``arm``'s parameters with ``n`` cable elements per link.

    Parameters
    ----------
    arm : Arm
        The arm (its parameters; its model kind and mode counts do not matter).
    n : int
        Elements per link, 1 to ``FEM_MAX_ELEMENTS``.
    **options
        Fields of :class:`FEMPlant`: ``view_modes``, ``step``, ``min_step``, ``spectral_radius``,
        ``axial_rigidity``, ``newton_tolerance``.

    Returns
    -------
    FEMPlant

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> fem_plant(Arm.from_preset(), 8).layout.size
    81
    """
    if not isinstance(arm, Arm):
        raise InputError("arm", type(arm).__name__, "must be an Arm")
    known = {f.name for f in dataclasses.fields(FEMPlant)} - {"parameters", "elements"}
    for key in options:
        if key not in known:
            raise InputError(key, options[key], f"is not an option of the finite-element plant (known: "
                                                f"{', '.join(sorted(known))})")
    return FEMPlant(arm.parameters, n, **options)
