"""The arm model: parameters -> modes -> dynamics (numpy and CasADi).

    B(q) qdd + h(q, qd) + K q + D qd = Q u

with ``q = (theta1, theta2, delta11, delta12, delta21, delta22)`` (rad, rad, m, m, m, m) for two
modes per link; with other mode counts the coordinates are
``(theta1, theta2, delta_11..delta_1n1, delta_21..delta_2n2)``. Torques ``u`` in N m.

Two models of the same assumed-modes kinematics:

* ``model="explicit"`` (default): De Luca & Siciliano's explicit model, B truncated to first
  order in the deflections (closed-form coefficients for two modes per link, the Lagrangian
  derivation of :mod:`flexcontrol.model.derivation` for other counts);
* ``model="exact"``: nothing truncated (:mod:`flexcontrol.model.exact`), with the axial
  shortening of the bent links (second-order kinematics: the centrifugal stiffening of a
  spinning link); B stays positive definite at any deflection;
* ``model="exact-no-shortening"``: the same without the axial shortening (linear kinematics
  along each link): it has the centrifugal softening of the deflections without the stiffening,
  and diverges spuriously at speed (a spun-up link); kept for comparison.

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm
>>> arm = Arm.from_preset("deluca-siciliano-1991")
>>> [round(float(f), 2) for f in arm.modes[0].frequency_hz]
[0.48, 1.8]
>>> arm.forward_dynamics(np.zeros(6), np.zeros(6), np.array([0.1, 0.0])).shape
(6,)
"""

from __future__ import annotations

import math
from functools import cached_property
from pathlib import Path

import numpy as np

from flexcontrol.model import equations

from flexcontrol.model import kinematics
from flexcontrol.model.coefficients import model_coefficients
from flexcontrol.errors import InputError, ModelValidityError
from flexcontrol.model.modes import LinkModes, clamped_mass_modes
from flexcontrol.model.parameters import ArmParameters

__all__ = ["Arm", "DEFAULT_MAX_DEFLECTION", "MODELS"]

#: Model kinds: the truncated explicit model, the exact model with the links' axial shortening and
#: the exact model without it.
MODELS = ("explicit", "exact", "exact-no-shortening")

#: Default validity limit of the small-deflection model: each link's tip deflection may not
#: exceed this fraction of its length.
DEFAULT_MAX_DEFLECTION = 0.25


class Arm:
    """A planar two-link flexible arm with its assumed modes and equations of motion.

    Build it from :class:`~flexcontrol.model.parameters.ArmParameters`, a preset or a TOML file. The
    object is immutable after construction: variants are made from new parameters
    (``Arm(dataclasses.replace(arm.parameters, ...))``).

    Parameters
    ----------
    parameters : ArmParameters
        Physical parameters (SI).
    model : {"explicit", "exact", "exact-no-shortening"}
        Which model of the kinematics (see the module docstring).
    """

    def __init__(self, parameters: ArmParameters, model: str = "explicit"):
        if not isinstance(parameters, ArmParameters):
            raise InputError("parameters", parameters, "must be an ArmParameters")
        if model not in MODELS:
            raise InputError("model", model, f"is not a model kind (known: {', '.join(MODELS)})")
        self._parameters = parameters
        self._model = model
        modes = []
        for i, link in enumerate(parameters.links, start=1):
            m, j = parameters.tip_loads(i)
            modes.append(clamped_mass_modes(link.length, link.density, link.flexural_rigidity, m, j, link.modes))
        self._modes: tuple[LinkModes, LinkModes] = (modes[0], modes[1])
        self._coefficients = model_coefficients(parameters, self._modes) if self.explicit else None
        if self.explicit:
            self._check_rest_inertia()

    def _check_rest_inertia(self) -> None:
        """Refuse parameters whose inertia matrix at rest (q = 0) is not positive definite to
        working precision (masses or inertias many orders of magnitude apart): every simulation,
        linearisation and design of such a model would fail on round-off."""
        from flexcontrol.errors import ParameterError
        from flexcontrol.model.validity import PD_TOLERANCE, scaled_smallest_eigenvalue

        with np.errstate(all="ignore"):
            lam = scaled_smallest_eigenvalue(self.mass_matrix(np.zeros(self.nq)))
        if not lam > PD_TOLERANCE:
            raise ParameterError("parameters", f"scaled smallest eigenvalue of B(0) {lam:.3g}",
                                 f"give an inertia matrix at rest that is not positive definite to working "
                                 f"precision (needs > {PD_TOLERANCE:g}; masses or inertias too far apart)")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_preset(cls, name: str = "deluca-siciliano-1991", *, model: str = "explicit") -> "Arm":
        """The arm of a built-in preset (default: the De Luca & Siciliano benchmark)."""
        return cls(ArmParameters.from_preset(name), model=model)

    @classmethod
    def from_file(cls, path: str | Path, *, model: str = "explicit") -> "Arm":
        """The arm described by a TOML parameter file."""
        return cls(ArmParameters.from_file(path), model=model)

    # ------------------------------------------------------------------ data
    @property
    def parameters(self) -> ArmParameters:
        return self._parameters

    @property
    def modes(self) -> tuple[LinkModes, LinkModes]:
        """Clamped-mass modes of link 1 and link 2."""
        return self._modes

    @property
    def model(self) -> str:
        """``"explicit"``, ``"exact"`` or ``"exact-no-shortening"``."""
        return self._model

    @property
    def exact(self) -> bool:
        """True for the exact models (the exact rotation of link 1's tip slope, nothing truncated)."""
        return self._model in ("exact", "exact-no-shortening")

    @property
    def shortening(self) -> bool:
        """True when the links' points move along them by their axial shortening (``"exact"``)."""
        return self._model == "exact"

    @property
    def explicit(self) -> bool:
        """True when the closed-form explicit model (two modes per link) is used."""
        return self._model == "explicit" and self._parameters.n_modes == (2, 2)

    def rest_state(self, theta=(0.0, 0.0)) -> np.ndarray:
        """The state at rest at joint angles ``theta`` (rad): undeformed links, zero rates.

        Returns
        -------
        ndarray, shape (2 nq,)
            ``x = (theta1, theta2, 0, ..., 0)``.

        Examples
        --------
        >>> Arm.from_preset().rest_state([0.5, -0.5])[:3].tolist()
        [0.5, -0.5, 0.0]
        """
        th = np.asarray(theta, dtype=float)
        if th.shape != (2,) or not np.all(np.isfinite(th)):
            raise InputError("theta", theta, "must be two finite joint angles in rad")
        x = np.zeros(2 * self.nq)
        x[:2] = th
        return x

    def equilibrium(self, theta=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
        """State and holding torques at rest at ``theta`` (rad) under gravity: deflected links
        and the torques (N m) that hold them (:func:`flexcontrol.model.loads.static_equilibrium`);
        without gravity :meth:`rest_state` and zero torques."""
        from flexcontrol.model.loads import static_equilibrium

        return static_equilibrium(self, theta)

    @property
    def coefficients(self) -> dict[str, float]:
        """The explicit model's b-, t- and h-coefficients (corrected); only for 2 + 2 modes."""
        if self._coefficients is None:
            raise InputError("coefficients", self._parameters.n_modes, "exist only for two modes per link")
        return dict(self._coefficients)

    @property
    def nq(self) -> int:
        """Number of generalised coordinates."""
        return 2 + self._modes[0].n + self._modes[1].n

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the coordinates: theta1, theta2, delta11, ..."""
        n1, n2 = self._modes[0].n, self._modes[1].n
        return ("theta1", "theta2") + tuple(f"delta1{j + 1}" for j in range(n1)) + tuple(
            f"delta2{j + 1}" for j in range(n2))

    @property
    def lengths(self) -> tuple[float, float]:
        return (self._parameters.link1.length, self._parameters.link2.length)

    @cached_property
    def stiffness_matrix(self) -> np.ndarray:
        """K = diag(0, 0, omega_1j^2 m1, ..., omega_2j^2 m2), N/m on the deflections."""
        m1, m2 = self._modes
        return np.diag(np.concatenate([[0.0, 0.0], m1.stiffness, m2.stiffness]))

    @cached_property
    def highest_frequency_hz(self) -> float:
        """Highest natural frequency of the arm with free (pinned) joints at rest, Hz.

        The pinned frequencies vary little with theta2; the maximum over theta2 in {0, pi/2, pi}
        is returned. A controller must sample above twice this (Nyquist) to resolve every
        modelled mode.
        """
        from scipy.linalg import eigh

        K = self.stiffness_matrix
        best = 0.0
        for th2 in (0.0, 0.5 * math.pi, math.pi):
            q = np.zeros(self.nq)
            q[1] = th2
            w2 = eigh(K, self.mass_matrix(q), eigvals_only=True)
            best = max(best, math.sqrt(max(float(w2[-1]), 0.0)) / (2 * math.pi))
        return best

    @cached_property
    def damping_matrix(self) -> np.ndarray:
        """D = diag(0, 0, 2 zeta_ij omega_ij m_i), N s/m."""
        m1, m2 = self._modes
        z1 = np.array(self._parameters.link1.damping)
        z2 = np.array(self._parameters.link2.damping)
        return np.diag(np.concatenate([[0.0, 0.0], 2 * z1 * m1.omega * m1.mass, 2 * z2 * m2.omega * m2.mass]))

    @cached_property
    def input_matrix(self) -> np.ndarray:
        """Q = (I_2 0)^T: the joint torques act on the joint coordinates only."""
        Q = np.zeros((self.nq, 2))
        Q[0, 0] = Q[1, 1] = 1.0
        return Q

    # ------------------------------------------------------------------ numpy evaluation
    def _check_q(self, q, name="q"):
        q = np.asarray(q, dtype=float)
        if q.shape[-1:] != (self.nq,) or q.ndim > 2:
            raise InputError(name, q.shape, f"must have shape ({self.nq},) or (N, {self.nq})")
        return q

    @cached_property
    def _derived(self):
        from flexcontrol.model.derivation import LagrangianModel

        return LagrangianModel(self._parameters, self._modes)

    @cached_property
    def _exact(self) -> dict:
        from flexcontrol.model.exact import exact_functions

        return exact_functions(self._parameters, self._modes, shortening=self.shortening)

    @cached_property
    def _native(self):
        """The compiled model (:class:`~flexcontrol.model.compiled.BoundModel`) or None: the
        parametric library of the arm's model kind and mode count with this arm's numbers
        (:mod:`flexcontrol.model.parametric`; ideal joints, no gravity), else a library of this arm."""
        from flexcontrol.model import parametric
        from flexcontrol.model.compiled import BoundModel, compiled_model

        if parametric.supports(self):
            key, name, functions, p = parametric.library(self)
            lib = compiled_model(key, functions, name, n_params=p.size)
            return None if lib is None else BoundModel(lib, p)
        lib = compiled_model((repr(self._parameters), self._model), lambda: {
            "fd": self.casadi_function("forward_dynamics"), "ode": self.casadi_function("ode"),
            "mass": self.casadi_function("mass_matrix"), "bias": self.casadi_function("bias_forces")},
            f"fc_model_{self._model.replace('-', '_')}")
        return None if lib is None else BoundModel(lib)

    def _eval(self, key: str, name: str, *args):
        """Evaluate a model function on (batches of) states: compiled if built, else CasADi."""
        single = args[0].ndim == 1
        arrs = [np.atleast_2d(a) for a in args]
        nat = self.__dict__.get("_native")
        if nat is not None:
            res = nat.batch(key, *arrs)
        else:
            res = np.asarray(self.casadi_function(name).map(arrs[0].shape[0])(*[a.T for a in arrs]))
            res = res.reshape(self.nq, -1, self.nq).transpose(1, 0, 2) if key == "mass" else res.T
        if key == "mass":
            res = res.reshape(-1, self.nq, self.nq)
        return res[0] if single else res

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Inertia matrix B(q).

        Parameters
        ----------
        q : ndarray, shape (nq,) or (N, nq)
            Coordinates (rad, m).

        Returns
        -------
        ndarray, shape (nq, nq) or (N, nq, nq)
            kg m^2 / kg m / kg blocks.
        """
        q = self._check_q(q)
        if not self.explicit:
            return self._eval("mass", "mass_matrix", q)
        ent = equations.inertia_entries(self._coefficients, q, equations.NUMPY)
        B = np.empty(q.shape[:-1] + (6, 6))
        for (i, j), v in ent.items():
            B[..., i, j] = v
            B[..., j, i] = v
        return B if self._rotors is None else B + self._rotors

    def bias_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis and centrifugal forces h(q, qd): N m on joints, N on deflections."""
        q = self._check_q(q)
        qd = self._check_q(qd, "qd")
        if not self.explicit:
            return self._eval("bias", "bias_forces", q, qd)
        return np.stack(np.broadcast_arrays(*equations.bias_entries(self._coefficients, q, qd, equations.NUMPY)), axis=-1)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Accelerations qdd = B^-1 (Q u - h - K q - D qd) by a Cholesky solve.

        Evaluated by the compiled model (a few microseconds for one state, a fraction of a
        microsecond per state in a batch; the first call builds it, or loads it from the cache
        of :mod:`flexcontrol.model.native`); without a C compiler by numpy (explicit model,
        LAPACK Cholesky) or CasADi's virtual machine.

        Parameters
        ----------
        q, qd : ndarray, shape (nq,) or (N, nq)
            Coordinates (rad, m) and rates (rad/s, m/s).
        u : ndarray, shape (2,) or (N, 2)
            Joint torques, N m.

        Returns
        -------
        ndarray
            Accelerations (rad/s^2, m/s^2), shaped like ``q``.

        Raises
        ------
        ModelValidityError
            If B(q) is not positive definite at some state.
        """
        q = self._check_q(q)
        qd = self._check_q(qd, "qd")
        u = np.asarray(u, dtype=float)
        if u.shape[-1:] != (2,):
            raise InputError("u", u.shape, "must have shape (2,) or (N, 2)")
        nat = self._native
        if nat is not None and q.ndim == 1 and qd.ndim == 1 and u.ndim == 1:
            out = nat.fd_single(q, qd, u)
        elif nat is not None:
            out = nat.batch("fd", np.atleast_2d(q), np.atleast_2d(qd), np.atleast_2d(u))
            out = out[0] if q.ndim == 1 else out
        else:
            return self._numpy_forward_dynamics(q, qd, u)
        if not math.isfinite(out.sum()):
            if np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(u)):
                raise ModelValidityError(
                    "q gives an inertia matrix that is not positive definite (deflections too large "
                    f"for the {self._model} model)")
        return out

    def _numpy_forward_dynamics(self, q, qd, u):
        B = self.mass_matrix(q)
        rhs = u @ self.input_matrix.T - self.bias_forces(q, qd) - q @ self.stiffness_matrix - qd @ self.damping_matrix
        if not self.ideal_loads:
            qq, qqd = np.broadcast_arrays(np.atleast_2d(q), np.atleast_2d(qd))
            f = np.asarray(self._loads.map(qq.shape[0])(qq.T, qqd.T)).T
            rhs = rhs + (f[0] if q.ndim == 1 and qd.ndim == 1 else f)
        try:
            L = np.linalg.cholesky(B)
        except np.linalg.LinAlgError:
            raise ModelValidityError(
                "q gives an inertia matrix that is not positive definite (deflections too large "
                f"for the {self._model} model)") from None
        y = np.linalg.solve(L, rhs[..., None])
        return np.linalg.solve(np.swapaxes(L, -1, -2), y)[..., 0]

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Total energy 1/2 qd^T B qd + 1/2 q^T K q + U(q), J (U: gravity's potential)."""
        q = self._check_q(q)
        qd = self._check_q(qd, "qd")
        B = self.mass_matrix(q)
        kin = 0.5 * np.einsum("...i,...ij,...j->...", qd, B, qd)
        pot = 0.5 * np.einsum("...i,i,...i->...", q, np.diag(self.stiffness_matrix), q)
        if self._parameters.gravity != (0.0, 0.0):
            pot = pot + self.potential_energy(q)
        return kin + pot

    def joint2_position(self, q: np.ndarray) -> np.ndarray:
        """Position of joint 2, m: shape (2,) or (N, 2)."""
        q = self._check_q(q)
        return np.stack(np.broadcast_arrays(*kinematics.joint2_position(self._modes, self.lengths, q, np,
                                                                       shortening=self.shortening)), axis=-1)

    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """Tip position (x, y), m, including deflections: shape (2,) or (N, 2)."""
        q = self._check_q(q)
        return np.stack(np.broadcast_arrays(*kinematics.tip_position(self._modes, self.lengths, q, np, exact=self.exact,
                                                                    shortening=self.shortening)), axis=-1)

    def tip_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Jacobian d tip / d q, shape (2, nq) or (N, 2, nq) (m/rad, m/m)."""
        q = self._check_q(q)
        f = self.casadi_function("tip_jacobian")
        qq = np.atleast_2d(q)
        out = np.asarray(f.map(qq.shape[0])(qq.T))  # (2, N*nq)
        J = out.reshape(2, qq.shape[0], self.nq).transpose(1, 0, 2)
        return J[0] if q.ndim == 1 else J

    def link_points(self, q: np.ndarray, n_points: int = 41) -> np.ndarray:
        """Points along the deformed links for drawing, m: shape (2, n_points, 2) or (N, ...)."""
        q = self._check_q(q)
        return kinematics.link_points(self._modes, self.lengths, q, n_points, exact=self.exact,
                                      shortening=self.shortening)

    def tip_deflections(self, q: np.ndarray) -> np.ndarray:
        """Tip deflections w_i(l_i) = sum_j phi_ij,e delta_ij of both links, m."""
        return kinematics.tip_deflections(self._modes, self._check_q(q))

    def check_state(self, q: np.ndarray, *, max_deflection: float = DEFAULT_MAX_DEFLECTION) -> None:
        """Raise :class:`ModelValidityError` if ``q`` is outside the model's validity region.

        The region: finite values, each link's tip deflection at most ``max_deflection`` times
        its length, and B(q) positive definite in the simulator's sense
        (:data:`flexcontrol.model.validity.PD_TOLERANCE`).
        """
        from flexcontrol.model.validity import state_defect

        q = self._check_q(q)
        lim = max_deflection * np.array(self.lengths)
        for qk in np.reshape(q, (-1, self.nq)):
            defect = state_defect(self, qk, lim)
            if defect is not None:
                raise ModelValidityError(defect[1] + (f" ({max_deflection:g} x its length)"
                                                      if defect[0] == "deflection" else ""))

    # ------------------------------------------------------------------ symbolic
    def symbolic(self, q, qd, u=None):
        """B, h, and (if ``u`` given) qdd as CasADi expressions of symbols ``q``, ``qd``, ``u``."""
        import casadi as ca

        ns = equations.CASADI
        nq = self.nq
        if self.explicit:
            Bent = equations.inertia_entries(self._coefficients, q, ns)
            hl = equations.bias_entries(self._coefficients, q, qd, ns)
        elif self.exact:
            Bm = self._exact["B"](q)
            hv = self._exact["h"](q, qd)
            Bent = {(i, j): Bm[i, j] for i in range(nq) for j in range(i, nq)}
            hl = [hv[i] for i in range(nq)]
        else:
            # compact exact form of the derivation's truncated B, h from its Christoffel symbols
            Bm = self._derived.compact_inertia(q)
            Bent = {(i, j): Bm[i, j] for i in range(nq) for j in range(i, nq)}
            hv = self._derived.compact_bias(q, qd, Bm)
            hl = [hv[i] for i in range(nq)]
        if self._rotors is not None:   # the drives' rotors: a constant inertia (flexcontrol.model.actuators)
            Bent = dict(Bent)
            for i, j in zip(*np.nonzero(np.triu(self._rotors))):
                Bent[int(i), int(j)] = Bent.get((int(i), int(j)), 0.0) + float(self._rotors[i, j])
        B = ca.SX.zeros(nq, nq) if isinstance(q, ca.SX) else ca.MX.zeros(nq, nq)
        for (i, j), v in Bent.items():
            B[i, j] = v
            B[j, i] = v
        h = ca.vertcat(*hl)
        if u is None:
            return B, h, None
        K = np.diag(self.stiffness_matrix)
        D = np.diag(self.damping_matrix)
        rhs = [(u[i] if i < 2 else 0.0) - hl[i] - K[i] * q[i] - D[i] * qd[i] for i in range(nq)]
        if not self.ideal_loads:
            f = self._loads(q, qd)
            rhs = [rhs[i] + f[i] for i in range(nq)]
        qdd = ca.vertcat(*equations.cholesky_solve(Bent, rhs, nq, ns))
        return B, h, qdd

    @cached_property
    def _rotors(self) -> np.ndarray | None:
        """The rotors' constant inertia matrix (:func:`~flexcontrol.model.actuators.rotor_inertia_matrix`)."""
        from flexcontrol.model.actuators import rotor_inertia_matrix

        return rotor_inertia_matrix(self._parameters, self._modes, self.nq)

    @property
    def ideal_loads(self) -> bool:
        """True without gravity and joint friction (:mod:`flexcontrol.model.loads`)."""
        p = self._parameters
        return p.gravity == (0.0, 0.0) and p.joint1.ideal and p.joint2.ideal

    @cached_property
    def _loads(self):
        """CasADi function ``(q, qd) -> -(dU/dq) - f(qd)``: the generalised forces of gravity and
        joint friction on the right-hand side (N m on joints, N on deflections)."""
        import casadi as ca

        from flexcontrol.model import loads

        p, nq, ns = self._parameters, self.nq, equations.CASADI
        q, qd = ca.SX.sym("q", nq), ca.SX.sym("qd", nq)
        U = loads.potential(p, self._modes, q, ns, exact=self.exact, shortening=self.shortening)
        fric = [loads.friction_torque(p.joint1, qd[0], ns), loads.friction_torque(p.joint2, qd[1], ns)]
        f = -ca.gradient(U, q) - ca.vertcat(*fric, ca.SX.zeros(nq - 2))
        return ca.Function("loads", [q, qd], [f], ["q", "qd"], ["f"])

    def potential_energy(self, q: np.ndarray) -> np.ndarray:
        """Potential of gravity ``U(q) = -g . c(q)``, J (0 without gravity; elastic energy apart).

        Parameters
        ----------
        q : ndarray, shape (nq,) or (N, nq)
            Coordinates (rad, m).

        Returns
        -------
        ndarray, shape () or (N,)
            J.
        """
        from flexcontrol.model import loads

        q = self._check_q(q)
        return np.asarray(loads.potential(self._parameters, self._modes, q, equations.NUMPY, exact=self.exact,
                                          shortening=self.shortening), dtype=float)

    @cached_property
    def _casadi(self) -> dict:
        import casadi as ca

        nq = self.nq
        q = ca.SX.sym("q", nq)
        qd = ca.SX.sym("qd", nq)
        u = ca.SX.sym("u", 2)
        x = ca.vertcat(q, qd)
        B, h, qdd = self.symbolic(q, qd, u)
        tip = ca.vertcat(*kinematics.tip_position(self._modes, self.lengths, q, equations.CASADI,
                                                  exact=self.exact, shortening=self.shortening))
        joint2 = ca.vertcat(*kinematics.joint2_position(self._modes, self.lengths, q, equations.CASADI,
                                                        shortening=self.shortening))
        K = ca.DM(self.stiffness_matrix)
        from flexcontrol.model.loads import potential

        U = potential(self._parameters, self._modes, q, equations.CASADI, exact=self.exact, shortening=self.shortening)
        energy = 0.5 * ca.dot(qd, B @ qd) + 0.5 * ca.dot(q, K @ q) + U
        fns = {
            "mass_matrix": ca.Function("mass_matrix", [q], [B], ["q"], ["B"]),
            "bias_forces": ca.Function("bias_forces", [q, qd], [h], ["q", "qd"], ["h"]),
            "forward_dynamics": ca.Function("forward_dynamics", [q, qd, u], [qdd], ["q", "qd", "u"], ["qdd"]),
            "ode": ca.Function("ode", [x, u], [ca.vertcat(qd, qdd)], ["x", "u"], ["xdot"]),
            "tip_position": ca.Function("tip_position", [q], [tip], ["q"], ["tip"]),
            "joint2_position": ca.Function("joint2_position", [q], [joint2], ["q"], ["joint2"]),
            "tip_jacobian": ca.Function("tip_jacobian", [q], [ca.jacobian(tip, q)], ["q"], ["J"]),
            "energy": ca.Function("energy", [q, qd], [energy], ["q", "qd"], ["E"]),
        }
        return fns

    def casadi_function(self, name: str):
        """A named CasADi function of the model.

        Names: ``mass_matrix(q)``, ``bias_forces(q, qd)``, ``forward_dynamics(q, qd, u)``,
        ``ode(x, u)`` (x = (q, qd)), ``tip_position(q)``, ``joint2_position(q)``,
        ``tip_jacobian(q)``, ``energy(q, qd)``.
        """
        fns = self._casadi
        if name not in fns:
            raise InputError("name", name, f"is not a model function (known: {', '.join(sorted(fns))})")
        return fns[name]

    def __repr__(self) -> str:
        f = ", ".join(f"{x:.3g}" for m in self._modes for x in m.frequency_hz)
        return f"Arm({self._parameters.name!r}, model={self._model!r}, modes={self._parameters.n_modes}, f=[{f}] Hz)"
