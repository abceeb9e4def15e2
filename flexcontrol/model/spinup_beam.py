"""The spin-up beam of Kane, Ryan & Banerjee (1987): a cantilever on a hub whose rotation is
prescribed, spun up from rest to a constant rate.

The benchmark (Kane, T. R., Ryan, R. R., Banerjee, A. K., "Dynamics of a cantilever beam attached
to a moving base", J. Guidance, Control, and Dynamics 10(2), 1987): a uniform beam of length
``L = 10 m``, mass per length ``rho = 1.2 kg/m`` (``A = 4e-4 m^2``, ``3000 kg/m^3``) and
``EI = 14000 N m^2`` (``E = 7e10 Pa``, ``I = 2e-7 m^4``), clamped to a hub on the rotation axis
(no tip mass, no gravity), whose rate follows

    theta'(t) = (Omega_s / T_s) (t - T_s / (2 pi) sin(2 pi t / T_s))   for t < T_s,
    theta'(t) = Omega_s                                                 after,

(``T_s = 15 s``, ``Omega_s = 6 rad/s``). Its first clamped-free frequency is 3.80 rad/s, below
``Omega_s``: the linear assumed-modes model (points at ``[x, w(x)]``: centrifugal softening
``omega^2 = omega_0^2 - Omega^2`` without the stiffening) diverges during the spin-up, while the
model with the axial shortening of the bent beam, ``u(x) = -1/2 int_0^x w'^2``, stays bounded
(the stiffening term ``-theta'^2 delta^T Gx delta``).

The assumed-modes model here is the arm's link 1 alone: ``N`` clamped-free modes
(:func:`~flexcontrol.model.modes.clamped_mass_modes` with no tip load) and the kinetic energy of
:func:`flexcontrol.model.exact._body` with a base at rest (``va = vb = 0``), with or without the
shortening, so that its equations are the arm's. With ``q = (theta, delta)``, ``B`` and ``h``
follow from the energy (CasADi, as in :func:`~flexcontrol.model.exact.exact_functions`); the hub
angle is prescribed, so only the deflection rows are integrated:

    B_dd(delta) delta'' = -B_dtheta(delta) theta'' - h_d(delta, delta', theta') - K delta.

The finite-element reference of the same beam is :mod:`flexcontrol.model.fem_beam`.

Examples
--------
>>> beam = SpinupBeam()
>>> round(float(beam.modes(1).omega[0]), 3)          # first clamped-free frequency, rad/s
3.798
>>> r = simulate_spinup(beam, modes=2, duration=2.0)
>>> r.status, round(r.largest_deflection, 2)    # m, lagging behind the hub
('success', -0.1)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexcontrol.checks import integer, positive
from flexcontrol.errors import InputError, ParameterError
from flexcontrol.model.modes import LinkModes, clamped_mass_modes

__all__ = ["SpinupBeam", "SpinupResult", "beam_functions", "simulate_spinup", "STATUSES"]

#: Statuses of a spin-up run: completed; the tip deflection left ``|w(L)| <= L`` (the model
#: diverged); the integrator (or the finite-element solver) failed.
STATUSES = ("success", "diverged", "solver-failed")


@dataclass(frozen=True)
class SpinupBeam:
    """The spin-up beam and its prescribed hub motion (defaults: Kane, Ryan & Banerjee's).

    Parameters
    ----------
    length : float
        Beam length L, m.
    density : float
        Mass per length rho A, kg/m.
    flexural_rigidity : float
        EI, N m^2.
    axial_rigidity : float
        EA, N (the finite-element beam only; the assumed-modes beam is inextensible).
    spin_time : float
        Duration of the spin-up T_s, s.
    spin_rate : float
        Final hub rate Omega_s, rad/s.
    """

    length: float = 10.0
    density: float = 1.2
    flexural_rigidity: float = 14000.0
    axial_rigidity: float = 2.8e7
    spin_time: float = 15.0
    spin_rate: float = 6.0

    def __post_init__(self) -> None:
        for name in ("length", "density", "flexural_rigidity", "axial_rigidity", "spin_time", "spin_rate"):
            object.__setattr__(self, name, positive(name, getattr(self, name), error=ParameterError))

    def hub_angle(self, t):
        """Prescribed hub angle theta(t), rad (``t`` in s, scalar or array)."""
        t = np.asarray(t, dtype=float)
        ts, w = self.spin_time, self.spin_rate
        c = ts / (2 * math.pi)
        during = w / ts * (0.5 * t**2 + c**2 * (np.cos(t / c) - 1.0))
        return np.where(t < ts, during, w * (t - 0.5 * ts))

    def hub_rate(self, t):
        """Prescribed hub rate theta'(t), rad/s."""
        t = np.asarray(t, dtype=float)
        ts, w = self.spin_time, self.spin_rate
        c = ts / (2 * math.pi)
        return np.where(t < ts, w / ts * (t - c * np.sin(t / c)), w)

    def hub_acceleration(self, t):
        """Prescribed hub acceleration theta''(t), rad/s^2."""
        t = np.asarray(t, dtype=float)
        ts, w = self.spin_time, self.spin_rate
        return np.where(t < ts, w / ts * (1.0 - np.cos(2 * math.pi * t / ts)), 0.0)

    def modes(self, n: int) -> LinkModes:
        """The first ``n`` clamped-free modes of the beam (no tip load)."""
        return clamped_mass_modes(self.length, self.density, self.flexural_rigidity, 0.0, 0.0, n)


@dataclass(frozen=True, eq=False)
class SpinupResult:
    """A spin-up run: samples up to the end or the stop.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times, s.
    tip_deflection : ndarray, shape (n,)
        Tip deflection in the rotating frame (the tip's coordinate perpendicular to the hub's
        x-axis), m.
    status : str
        One of :data:`STATUSES`.
    message : str
        What happened, with the time.
    model : str
        ``"stiffened:N"``, ``"linear:N"`` (N modes) or ``"fem:N"`` (N elements).
    """

    t: np.ndarray
    tip_deflection: np.ndarray
    status: str
    message: str
    model: str

    @property
    def success(self) -> bool:
        return self.status == "success"

    @property
    def largest_deflection(self) -> float:
        """The tip deflection of largest magnitude (signed), m."""
        return float(self.tip_deflection[np.argmax(np.abs(self.tip_deflection))])


def _link(beam: SpinupBeam, n: int):
    from flexcontrol.model.parameters import Link

    return Link(beam.length, beam.density, beam.flexural_rigidity, modes=n)


def beam_functions(beam: SpinupBeam, n: int, *, shortening: bool = True):
    """The deflection accelerations of the beam on its prescribed hub, a CasADi function.

    Parameters
    ----------
    beam : SpinupBeam
    n : int
        Number of clamped-free modes (1 to 8).
    shortening : bool
        With the axial shortening (the stiffened model) or without (the linear model).

    Returns
    -------
    casadi.Function
        ``acc(d, dd, thd, thdd) -> ddd``: deflections (m), their rates (m/s), the hub rate
        (rad/s) and acceleration (rad/s^2) to the deflection accelerations (m/s^2).
    """
    import casadi as ca

    from flexcontrol.model.exact import _body, mode_integrals

    n = integer("n", n, low=1, high=8)
    modes = beam.modes(n)
    I = mode_integrals(_link(beam, n), modes)
    q, qd = ca.SX.sym("q", n + 1), ca.SX.sym("qd", n + 1)
    d = [q[1 + k] for k in range(n)]
    dd = [qd[1 + k] for k in range(n)]
    T = 0.5 * _body(I, 0.0, 0.0, 0.0, qd[0], d, dd, shortening)
    B = ca.hessian(T, qd)[0]
    h = ca.jtimes(B @ qd, q, qd) - ca.gradient(T, q)
    thdd = ca.SX.sym("thdd")
    K = ca.DM(np.diag(modes.stiffness))
    delta = q[1:]
    rhs = -B[1:, 0] * thdd - h[1:] - K @ delta
    acc = ca.solve(B[1:, 1:], rhs)
    return ca.Function("acc", [delta, qd[1:], qd[0], thdd], [acc], ["d", "dd", "thd", "thdd"], ["ddd"])


def simulate_spinup(beam: SpinupBeam | None = None, *, modes: int = 4, shortening: bool = True,
                    duration: float = 20.0, samples_per_second: float = 20.0, rtol: float = 1e-10,
                    atol: float = 1e-12) -> SpinupResult:
    """The assumed-modes spin-up beam from rest (straight, ``delta = 0``) over ``duration``.

    Parameters
    ----------
    beam : SpinupBeam, optional
        Default :class:`SpinupBeam()` (Kane, Ryan & Banerjee's).
    modes : int
        Clamped-free modes, 1 to 8.
    shortening : bool
        With the axial shortening (stiffened) or without (linear; diverges above the first
        clamped-free frequency).
    duration : float
        Simulated time, s.
    samples_per_second : float
        Output samples per second (the integrator's steps are its own).
    rtol, atol : float
        Tolerances of the DOP853 integrator (relative; absolute, m and m/s).

    Returns
    -------
    SpinupResult
        Status ``"diverged"`` when ``|w(L)|`` exceeds the beam length (the run stops there, the
        samples up to it kept), ``"solver-failed"`` when the integrator fails.
    """
    from scipy.integrate import solve_ivp

    beam = SpinupBeam() if beam is None else beam
    if not isinstance(beam, SpinupBeam):
        raise InputError("beam", type(beam).__name__, "must be a SpinupBeam")
    duration = positive("duration", duration)
    n = integer("modes", modes, low=1, high=8)
    acc = beam_functions(beam, n, shortening=shortening)
    phi_e = beam.modes(n).phi_e
    name = f"{'stiffened' if shortening else 'linear'}:{n}"

    def rhs(t, x):
        a = acc(x[:n], x[n:], float(beam.hub_rate(t)), float(beam.hub_acceleration(t)))
        return np.concatenate([x[n:], np.asarray(a).ravel()])

    def escaped(t, x):
        return beam.length - abs(float(phi_e @ x[:n]))

    escaped.terminal = True
    grid = np.linspace(0.0, duration, max(2, int(round(duration * samples_per_second)) + 1))
    sol = solve_ivp(rhs, (0.0, duration), np.zeros(2 * n), method="DOP853", t_eval=grid, events=escaped,
                    rtol=rtol, atol=atol)
    t, w = sol.t, phi_e @ sol.y[:n]
    if sol.status == 1:
        te = float(sol.t_events[0][0])
        t, w = np.append(t, te), np.append(w, phi_e @ sol.y_events[0][0][:n])
        return SpinupResult(t, w, "diverged", f"the tip deflection reached the beam length {beam.length:g} m at "
                                              f"t = {te:.4g} s (hub rate {float(beam.hub_rate(te)):.3g} rad/s)", name)
    if sol.status < 0 or not np.all(np.isfinite(w)):
        keep = np.isfinite(w)
        return SpinupResult(t[keep], w[keep], "solver-failed", f"the integrator stopped: {sol.message}", name)
    return SpinupResult(t, w, "success", f"reached t = {duration:.6g} s", name)
