"""Grey-box identification of an arm from a record of its joint angles and torques.

The unknowns are the flexural rigidity EI of each link, the payload mass and modal damping
(one ratio for every mode, or one per link), optionally each joint's viscous and Coulomb friction
(:mod:`flexcontrol.identify.unknowns`); everything else is taken from the start arm. The
estimate minimises the sum of squared differences between the measured joint angles and those
of the candidate arm simulated open loop from rest under the measured torques
(:func:`scipy.optimize.least_squares`, trust-region reflective), in scaled unknowns: the
logarithms of EI, payload mass and damping ratio, so that every unknown is relative and
positive. Standard errors and correlations come from the Jacobian at the solution,
``cov = s^2 (J^T J)^-1`` with the residual variance ``s^2 = |r|^2 / (m - p)``, mapped to the
physical unknowns.

Model error. The candidate is simulated with the start arm's model and mode count (the
explicit model, two modes per link, for a preset-like start): fast enough for the hundred or
so simulations a fit takes. A record from a richer plant (the exact model, three modes per
link) leaves the truncation of the explicit inertia matrix and the third modes unmodelled;
they are small while the deflections are small (the excitation of
:mod:`flexcontrol.identify.excitation` keeps the tips within 3 % of the link lengths) and the
band stays below the highest free-joint mode of the fitted model (the angle error is low-passed
at the top of that band), and the fit absorbs the rest into the estimates. Measured on the
identification scenario (exact model, 3 modes per link, 1 % damping, EI2 x0.85, payload
0.15 kg, 16-bit encoders, 20 s): EI1 0.1 %, EI2 0.8 % and the payload 1.7 % low, damping
within 0.1 %, in 120 simulations (about 55 s with nothing compiled yet). The standard errors
assume white residuals; there the residual is mostly model error, and the errors of the
estimates are 2 (damping) to 20 (EI1) times their standard errors.

Examples
--------
>>> import numpy as np
>>> from flexcontrol import Arm
>>> from flexcontrol.identify import design_excitation, JointRecord, identify
>>> arm = Arm.from_preset()
>>> exc = design_excitation(arm, 2.0)
>>> from flexcontrol import simulate
>>> tr = simulate(arm, np.zeros(6), duration=2.0, torque=held(exc.t, exc.u), dt=exc.step)
>>> rec = JointRecord(tr.t, tr.q[:, :2], tr.u)
>>> fit = identify(rec, arm, max_evaluations=3)
>>> sorted(fit.estimates)
['damping', 'link1.flexural_rigidity', 'link2.flexural_rigidity', 'payload.mass']
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from flexcontrol.checks import integer, nonnegative
from flexcontrol.errors import InputError
from flexcontrol.identify.data import JointRecord, held
from flexcontrol.identify.excitation import excitation_band
from flexcontrol.identify.unknowns import unknowns_for

__all__ = ["Identification", "identify", "DAMPING_MODES", "STARTS"]

#: How damping is estimated: one ratio for every mode, or one ratio per link.
DAMPING_MODES = ("all", "per-link")
#: Where the fit starts: the start arm's values, or the frequency-domain start of
#: :func:`flexcontrol.identify.frf.frf_start` (falling back to the arm's values with a warning).
STARTS = ("arm", "frf")
#: Relative step of the finite-difference Jacobian in the scaled unknowns. The simulation is
#: integrated to rtol 1e-10; a step of 1e-5 keeps the truncation and the integration noise of
#: the difference quotient both below 1e-4 of a column.
DIFF_STEP = 1e-5
#: Integrator tolerance of every candidate simulation.
SIM_RTOL = 1e-10
#: Order of the Butterworth low-pass applied (forwards and backwards) to the angle error.
FILTER_ORDER = 4
#: The first stage fits this many periods of the arm's lowest free-joint frequency: short enough
#: that a start 20 % off in EI is within a quarter period of phase on that mode.
FIRST_PERIODS = 3.0
#: Each stage's horizon over the previous one's.
HORIZON_GROWTH = 2.5


@dataclass(frozen=True)
class Identification:
    """The result of :func:`identify` (in the manner of SciPy's ``OptimizeResult``).

    Attributes
    ----------
    parameters : ArmParameters
        The start parameters with the estimates in place (damping: one ratio per mode).
    estimates : dict
        ``link1.flexural_rigidity``, ``link2.flexural_rigidity`` (N m^2), ``payload.mass`` (kg)
        and ``damping`` (a ratio, or a pair: link 1, link 2).
    standard_errors : dict
        Their standard errors (same keys and units), from the Jacobian at the solution.
    correlations : dict
        ``names`` (the unknowns, in order) and ``matrix`` (their correlation coefficients, from
        the same covariance): a pair near +-1 is not separable by the record.
    start : dict
        The start values (same keys).
    rms_rad : float
        RMS of the joint-angle residual at the solution, rad.
    success, status, message : bool, int, str
        From the optimiser.
    info : dict
        ``evaluations`` (simulations), ``wall_time_s``, ``model``, ``samples``.
    """

    parameters: object
    estimates: dict
    standard_errors: dict
    start: dict
    rms_rad: float
    success: bool
    status: int
    message: str
    info: dict = field(default_factory=dict)
    correlations: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The result as plain data (for JSON)."""
        return {"estimates": self.estimates, "standard_errors": self.standard_errors, "start": self.start,
                "correlations": self.correlations, "rms_rad": self.rms_rad, "success": self.success,
                "status": self.status, "message": self.message, **self.info}


class _Problem:
    """Scaled unknowns <-> arm, and the residual of one candidate."""

    def __init__(self, arm, record: JointRecord, damping: str, friction: bool = False, curvature_weight: float = 1.0,
                 hubs: bool = False):
        from flexcontrol.model.arm import Arm

        self.arm, self.record, self.per_link = arm, record, damping == "per-link"
        self.base = arm.parameters
        self.unknowns = unknowns_for(self.base, damping=damping, friction=friction, hubs=hubs)
        lo = np.array([u.scaled(u.bounds[0]) for u in self.unknowns])
        hi = np.array([u.scaled(u.bounds[1]) for u in self.unknowns])
        self.bounds = (lo, hi)
        x0 = np.array([u.scaled(u.start) if u.start > 0 else 0.0 for u in self.unknowns])
        self.x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        self.torque = held(record.t - record.t[0], record.u)
        self.q0 = np.zeros(arm.nq)
        self.q0[:2] = record.theta[0]
        self.evaluations = 0
        self._arm_cls = Arm
        self.sos, self.cutoff, self.horizons = _filter(arm, record), None, _horizons(arm, record)
        if self.sos is not None:
            self.cutoff = excitation_band(arm)[1]
        self.kappa_scale = None   # rad per 1/m of each curvature channel in the residual
        if record.kappa is not None and curvature_weight > 0:
            s_theta = float(np.sqrt(np.mean((record.theta - record.theta[0]) ** 2)))
            s_kappa = np.sqrt(np.mean((record.kappa - record.kappa[0]) ** 2, axis=0))
            self.kappa_scale = curvature_weight * s_theta / np.maximum(s_kappa, 1e-300)

    def start_at(self, values: dict) -> None:
        """Start from ``values`` (by unknown name) where given, within the bounds."""
        lo, hi = self.bounds
        x0 = np.array([u.scaled(values[u.name]) if values.get(u.name, 0) > 0 else x
                       for u, x in zip(self.unknowns, self.x0)])
        self.x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)

    def values(self, x) -> np.ndarray:
        """Physical values of the unknowns (units: :mod:`flexcontrol.identify.unknowns`)."""
        return np.array([u.value(xi) for u, xi in zip(self.unknowns, x)])

    def parameters(self, x):
        p = self.base
        for u, v in zip(self.unknowns, self.values(x)):
            p = u.set(p, v)
        return p

    def residual(self, x, samples: int) -> np.ndarray:
        """Low-passed joint-angle error (rad) of candidate ``x`` over the first ``samples``."""
        from flexcontrol.sim.simulator import simulate

        self.evaluations += 1
        arm = self._arm_cls(self.parameters(x), model=self.arm.model)
        rec = self.record
        tr = simulate(arm, self.q0, duration=(samples - 1) * rec.step, torque=self.torque, dt=rec.step,
                      rtol=SIM_RTOL, atol=1e-12)
        th = np.asarray(tr.q[:, :2])
        if len(th) < samples:  # a candidate the model cannot follow: hold its last state
            th = np.vstack([th, np.repeat(th[-1:], samples - len(th), axis=0)])
        err = th[:samples] - rec.theta[:samples]
        if self.kappa_scale is not None:   # root curvatures, in rad of angle error per channel
            from flexcontrol.linear.system import root_curvature_matrix

            q = np.asarray(tr.q)[:samples]
            kap = q @ root_curvature_matrix(arm).T
            if len(kap) < samples:
                kap = np.vstack([kap, np.repeat(kap[-1:], samples - len(kap), axis=0)])
            err = np.hstack([err, (kap - rec.kappa[:samples]) * self.kappa_scale])
        if self.sos is not None:
            from scipy.signal import sosfiltfilt

            err = sosfiltfilt(self.sos, err, axis=0)
        return err.ravel()

    def names(self) -> list[str]:
        return [u.name for u in self.unknowns]

    def units(self) -> dict:
        return {u.name: u.unit for u in self.unknowns}

    def as_dict(self, v) -> dict:
        """``{name: value}``; per-link damping as one entry ``damping``, a pair (link 1, link 2)."""
        out = dict(zip(self.names(), (float(a) for a in v)))
        if self.per_link:
            out["damping"] = [out.pop("damping.link1"), out.pop("damping.link2")]
        return out


def _filter(arm, record: JointRecord):
    """Zero-phase low-pass (second-order sections) at the top of the band the model represents
    (:func:`~flexcontrol.identify.excitation.excitation_band`), or None if the record's Nyquist
    frequency lies below it."""
    from scipy.signal import butter

    fc = excitation_band(arm)[1]
    if fc >= 0.8 * 0.5 / record.step:
        return None
    return butter(FILTER_ORDER, fc, btype="low", fs=1.0 / record.step, output="sos")


def _horizons(arm, record: JointRecord) -> list[int]:
    """Sample counts of the fit's stages: from :data:`FIRST_PERIODS` periods of the arm's lowest
    free-joint frequency, growing by :data:`HORIZON_GROWTH`, to the whole record."""
    from flexcontrol.linear.modal import modal_analysis

    f1 = float(np.min(modal_analysis(arm, [0.0]).frequencies_hz))
    n, h, out = len(record.t), FIRST_PERIODS / f1, []
    while h < record.duration:
        out.append(int(round(h / record.step)) + 1)
        h *= HORIZON_GROWTH
    return [k for k in out if k < n] + [n]


def _covariance(prob: _Problem, sol):
    """Standard errors of the physical unknowns and the correlation matrix, from the Jacobian at
    the solution (``cov = s^2 (J^T J)^-1`` in the scaled unknowns)."""
    J, r = sol.jac, sol.fun
    m, n = J.shape
    s2 = float(r @ r) / max(m - n, 1)
    try:
        cov = s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return np.full(n, math.inf), np.full((n, n), math.nan)
    se_log = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se_log, se_log)
    return prob.values(sol.x) * se_log, corr   # d(value) = value d(log value)


def identify(record: JointRecord, arm, *, damping: str = "all", friction: bool = False,
             max_evaluations: int = 200, progress=None, start: str = "arm",
             curvature_weight: float = 1.0, hubs: bool = False) -> Identification:
    """Estimate EI per link, the payload mass, modal damping (and joint friction) from a joint
    record.

    Parameters
    ----------
    record : JointRecord
        Measured joint angles (rad) and torques (N m); the arm is at rest at ``t[0]``.
    arm : Arm
        The start arm: its values start the fit and its other parameters, model kind and mode
        counts are kept.
    damping : {"all", "per-link"}
        One damping ratio for every mode, or one per link.
    friction : bool
        Also estimate each joint's viscous and Coulomb friction (:mod:`flexcontrol.model.loads`).
    max_evaluations : int
        Simulations allowed (>= 1): each stage may take as many iterations as the remaining
        simulations allow at one plus the number of unknowns per iteration (its Jacobian), and
        takes one at least.
    progress : callable, optional
        Called as ``progress(evaluations, values)`` after each simulation.
    start : {"arm", "frf"}
        Start from the arm's values, or from the frequency-domain start of
        :func:`~flexcontrol.identify.frf.frf_start` (EI per link and the payload from the
        resonances, damping from the best-resolved one); if the record does not allow it (too
        short, too little excitation, no resonance), the fit starts from the arm's values with a
        :class:`~flexcontrol.errors.FlexcontrolWarning` saying why. ``info["frf"]`` has its modes.
    curvature_weight : float
        Weight (>= 0) of the measured root curvatures, if the record has them: each curvature
        channel's error is scaled by ``curvature_weight * s_theta / s_kappa_i`` (the RMS of the
        measured angles over that channel's RMS, both about their first sample), so that a
        relative error weighs alike in every channel; 0 fits the joint angles only.
    hubs : bool
        Also estimate each hub's rotary inertia (kg m^2).

    Returns
    -------
    Identification
    """
    from scipy.optimize import least_squares

    if not isinstance(record, JointRecord):
        raise InputError("record", type(record).__name__, "must be a JointRecord")
    if damping not in DAMPING_MODES:
        raise InputError("damping", damping, f"must be one of {', '.join(DAMPING_MODES)}")
    max_evaluations = integer("max_evaluations", max_evaluations, low=1)
    if start not in STARTS:
        raise InputError("start", start, f"must be one of {', '.join(STARTS)}")
    curvature_weight = nonnegative("curvature_weight", curvature_weight)
    started = time.perf_counter()
    prob = _Problem(arm, record, damping, friction=bool(friction), curvature_weight=curvature_weight, hubs=bool(hubs))
    frf_info = _frf_start(prob, record, arm, damping) if start == "frf" else None

    x, stages = prob.x0, []
    for samples in prob.horizons:
        def fun(x, samples=samples):
            r = prob.residual(x, samples)
            if progress is not None:
                progress(prob.evaluations, prob.as_dict(prob.values(x)))
            return r

        budget = max(1, (max_evaluations - prob.evaluations) // (len(x) + 1))  # iterations: 1 + len(x) runs each
        sol = least_squares(fun, x, bounds=prob.bounds, method="trf", x_scale=1.0, diff_step=DIFF_STEP,
                            max_nfev=budget, xtol=1e-6, ftol=1e-8, gtol=1e-8)
        x = sol.x
        stages.append({"horizon_s": (samples - 1) * record.step, "evaluations": prob.evaluations,
                       **prob.as_dict(prob.values(x))})
    v = prob.values(sol.x)
    se, corr = _covariance(prob, sol)
    rms, extra = _residual_summary(prob, sol.fun, frf_info)
    return Identification(prob.parameters(sol.x), prob.as_dict(v), prob.as_dict(se), prob.as_dict(prob.values(prob.x0)),
                          rms, bool(sol.success), int(sol.status), str(sol.message),
                          {"evaluations": prob.evaluations, "wall_time_s": time.perf_counter() - started,
                           "model": f"{arm.model}, {'+'.join(str(m.n) for m in arm.modes)} modes",
                           "samples": len(record.t), "units": prob.units(),
                           "cutoff_hz": prob.cutoff, "stages": stages, "start_from": start, **extra},
                          {"names": prob.names(), "matrix": np.round(corr, 6).tolist()})


def _frf_start(prob: _Problem, record: JointRecord, arm, damping: str) -> dict:
    """Move the problem's start to the FRF start; on a record that does not allow it, warn and
    keep the arm's values. Returns the FRF start's summary (``used``, its modes, or ``reason``)."""
    import warnings

    from flexcontrol.errors import FlexcontrolWarning
    from flexcontrol.identify.frf import frf_start

    try:
        fs = frf_start(record, arm, damping=damping)
    except InputError as err:
        warnings.warn(f"identify: no FRF start ({err}); starting from the arm's values", FlexcontrolWarning,
                      stacklevel=3)
        return {"used": False, "reason": str(err)}
    prob.start_at(fs.start)
    return {"used": True, **fs.to_dict()}


def _residual_summary(prob: _Problem, fun: np.ndarray, frf_info) -> tuple[float, dict]:
    """RMS of the angle residual (rad) and the info entries of the curvature channels and FRF start."""
    res = fun.reshape(-1, 2 if prob.kappa_scale is None else 4)
    extra = {} if prob.kappa_scale is None else {
        "rms_curvature_per_m": np.sqrt(np.mean((res[:, 2:] / prob.kappa_scale) ** 2, axis=0)).tolist(),
        "curvature_scale_rad_m": prob.kappa_scale.tolist()}
    if frf_info is not None:
        extra["frf"] = frf_info
    return float(np.sqrt(np.mean(res[:, :2] ** 2))), extra
