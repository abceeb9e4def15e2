"""State estimation (Kalman filter) and LQG output feedback from encoders and strain gauges.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.design.estimation import design_lqg
>>> design_lqg(Arm.from_preset(), theta_ref=(0.5, 0.5)).stable
True
"""

from __future__ import annotations

import copy

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from flexcontrol.design.base import (DEFAULT_RATE, Design, LoopModel, _check_observable, _positive, _setup,
                                     _u_ff, _x_ref)
from flexcontrol.design.lqr import design_lqr
from flexcontrol.design.setpoint import MovingReference, resolve_transition
from flexcontrol.errors import InputError
from flexcontrol.linear.system import OUTPUT_GROUPS, check_arm, check_configuration, linearize_matrices, root_curvature_matrix
from flexcontrol.model.arm import Arm

__all__ = ["DEFAULT_NOISE", "PROCESS_NOISE_LEVELS", "Estimator", "LQGController", "MeasurementModel", "measurement_model", "design_lqe", "design_lqg"]


class LQGController:
    """Kalman filter (current-estimator form) plus state feedback on the estimate.

    At each sample: ``xhat = xpred + M (y - y_lin - C xpred)``, ``u = u_ff - K (xhat - dx_ref)``,
    ``xpred = Ad xhat + Bd (u - u_lin)`` (deviations from the linearisation point ``(x_lin,
    u_lin)``). Under gravity the linearisation point is the deflected equilibrium and ``u_lin``
    its holding torques (N m), so the filter is driven by the applied torque less the torque
    that holds the arm there; ``u_ff`` (N m) holds the arm at the target. Without gravity both
    are zero. On the first call after :meth:`reset` the joint-angle estimates start from the
    encoder readings, and the set-point starts its ``transition`` (a step without one) from them.
    """

    def __init__(self, *, K, M, Ad, Bd, C, x_lin, y_lin, x_ref, joint_rows=(0, 1), transition=None,
                 u_lin=None, u_ff=None):
        self.K, self.M, self.Ad, self.Bd, self.C = (np.array(a, dtype=float) for a in (K, M, Ad, Bd, C))
        self.x_lin = np.array(x_lin, dtype=float)
        self.y_lin = np.array(y_lin, dtype=float)
        self.x_ref = np.array(x_ref, dtype=float)
        self.u_lin = np.zeros(2) if u_lin is None else np.array(u_lin, dtype=float).reshape(2)
        self.u_ff = None if u_ff is None else np.array(u_ff, dtype=float).reshape(2)
        self.reference = MovingReference(self.x_ref, transition)
        self._joint_rows = tuple(joint_rows)
        self._xpred = None

    def reset(self) -> None:
        """Forget the estimate and the transition."""
        self._xpred = None
        self.reference.reset()

    @property
    def estimate(self) -> np.ndarray | None:
        """The last predicted state (absolute, rad, m, rad/s, m/s), or None before the first call."""
        return None if self._xpred is None else self._xpred + self.x_lin

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        dy = np.asarray(y, dtype=float) - self.y_lin
        if self._xpred is None:
            self._xpred = np.zeros(len(self.x_lin))
            for i, r in enumerate(self._joint_rows):
                if r is not None:
                    self._xpred[i] = dy[r]
            self.reference.start(t, self._xpred[:2] + self.x_lin[:2])
        xhat = self._xpred + self.M @ (dy - self.C @ self._xpred)
        if self.u_ff is None:       # no gravity: deviations and torques coincide
            u = -self.K @ (xhat - (self.reference(t) - self.x_lin))
            self._xpred = self.Ad @ xhat + self.Bd @ u
            return u
        u = self.u_ff - self.K @ (xhat - (self.reference(t) - self.x_lin))
        self._xpred = self.Ad @ xhat + self.Bd @ (u - self.u_lin)
        return u

    def linear_schedule(self, times, y0) -> dict:
        """The filter and feedback over a run as one linear system, for the simulator's compiled
        loop (:mod:`flexcontrol.sim.feedback`): with ``dy = y - y_lin`` and the state ``xi`` (the
        prediction), ``u_k = Cc xi + Dc dy + f_k``, ``xi <- Ac xi + Bc dy + e_k`` (the same
        equations as :meth:`__call__`, composed). ``y0`` is the first reading (it starts the
        estimate and the set-point's transition); the controller's own state is left as it was.
        Returns ``A, B, C, D`` (the matrices), ``e`` (n, nx), ``f`` (n, 2) N m, ``xi0``, ``ylin``."""
        times = np.asarray(times, dtype=float)
        dy0 = np.asarray(y0, dtype=float) - self.y_lin
        xi0 = np.zeros(len(self.x_lin))
        for i, r in enumerate(self._joint_rows):
            if r is not None:
                xi0[i] = dy0[r]
        ref = copy.deepcopy(self.reference)
        ref.reset()
        ref.start(float(times[0]), xi0[:2] + self.x_lin[:2])
        uff = np.zeros(2) if self.u_ff is None else self.u_ff
        f = uff + (ref.over(times) - self.x_lin) @ self.K.T
        IMC = np.eye(len(self.x_lin)) - self.M @ self.C
        Cc, Dc = -self.K @ IMC, -self.K @ self.M
        return {"A": self.Ad @ IMC + self.Bd @ Cc, "B": self.Ad @ self.M + self.Bd @ Dc, "C": Cc, "D": Dc,
                "e": (f - self.u_lin) @ self.Bd.T, "f": f, "xi0": xi0, "ylin": self.y_lin.copy()}


_SENSOR_GROUPS = ("joints", "curvature")


def _noise_vector(noise_std, n, field_name="noise_std"):
    try:
        s = np.broadcast_to(np.asarray(noise_std, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise InputError(field_name, noise_std, f"must be one or {n} standard deviations") from None
    if not np.all(np.isfinite(s)) or np.any(s < 0):
        raise InputError(field_name, noise_std, "must be finite standard deviations >= 0")
    return s


#: Default sensor noise (standard deviations): encoders 1e-4 rad, root curvature 1e-3 1/m.
DEFAULT_NOISE = (1e-4, 1e-4, 1e-3, 1e-3)


def measurement_model(arm: Arm, *, noise_std=DEFAULT_NOISE, seed: int = 0, rate: float | None = None,
                      encoder_resolution: float = 0.0):
    """Joint encoders and root strain gauges: ``y = (theta1, theta2, kappa1, kappa2) + noise``.

    The noise is Gaussian, white, and deterministic: a sample always gets the same draw for a
    given seed, however often the sensor is called (:class:`MeasurementModel`).

    Parameters
    ----------
    arm : Arm
        The arm.
    noise_std : float or sequence of 4 floats
        Standard deviations: encoders (rad), root curvatures (1/m).
    seed : int
        Seed of the noise.
    rate : float, optional
        Sample rate of the loop, Hz: the draws of its samples are generated in blocks.
    encoder_resolution : float
        Angle per encoder count, rad (``2 pi / 2**16`` for a 16-bit encoder); 0: unquantised.
        Sensor latency is the simulator's (a delay of whole samples), not the sensor's.

    Returns
    -------
    MeasurementModel
        ``y = sensor(t, x)``, shape (4,); ``sensor.reseed(n)`` draws the noise from seed ``n``.

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> sensor = measurement_model(Arm.from_preset(), noise_std=0.0)
    >>> sensor(0.0, np.r_[0.1, 0.2, np.zeros(10)]).tolist()
    [0.1, 0.2, 0.0, 0.0]
    >>> noisy = measurement_model(Arm.from_preset(), seed=3)
    >>> bool(np.array_equal(noisy(0.5, np.zeros(12)), noisy(0.5, np.zeros(12))))
    True
    >>> counts = measurement_model(Arm.from_preset(), noise_std=0.0, encoder_resolution=0.01)
    >>> counts(0.0, np.r_[0.1234, -0.0567, np.zeros(10)])[:2].round(12).tolist()
    [0.12, -0.06]
    """
    check_arm(arm)
    s = _noise_vector(noise_std, 4)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError("seed", seed, "must be an integer >= 0")
    Cq = np.vstack([np.eye(2, arm.nq), root_curvature_matrix(arm)])
    if isinstance(encoder_resolution, bool) or not isinstance(encoder_resolution, (int, float)) or not (
            math.isfinite(encoder_resolution) and encoder_resolution >= 0):
        raise InputError("encoder_resolution", encoder_resolution, "must be an angle per count >= 0 in rad")
    res = (float(encoder_resolution),) * 2 + (0.0, 0.0)
    sensor = MeasurementModel(Cq, s, int(seed), rate=rate, outputs=("theta1", "theta2", "kappa1", "kappa2"),
                              resolution=res)
    return sensor


class MeasurementModel:
    """``y = C q + noise``: a linear sensor with deterministic white Gaussian noise.

    Every sample gets the same draw for a given seed however often it is called. With a
    ``rate``, the samples on its grid (``t * rate`` within 1e-6 of an integer ``k >= 0``) take
    their draws from a counter-based Philox stream (key from the seed) at sample index ``k``,
    generated a block of :attr:`BLOCK` samples at a time (a fraction of a microsecond per
    sample); any other time ``t`` takes one Philox block at counter ``round(t * 1e9)`` under
    another key. Uniforms become normals by the Box-Muller transform.

    Parameters
    ----------
    C : ndarray, shape (ny, nq)
        Output matrix on the generalised coordinates (rad, m).
    noise_std : ndarray, shape (ny,)
        Standard deviations, in the outputs' units.
    seed : int
        Seed of the noise (:meth:`reseed` changes it).
    rate : float, optional
        Sample rate of the loop the sensor serves, Hz.
    outputs : tuple of str, optional
        Names of the outputs (kept as ``outputs``).
    resolution : ndarray, shape (ny,), optional
        Quantisation step of each output, in its units (an encoder's angle per count, rad);
        0 for an unquantised output. The noisy value is rounded to the nearest step, as a
        counter reads it.
    """

    #: Samples drawn at once on the rate's grid.
    BLOCK = 1024

    def __init__(self, C, noise_std, seed: int, rate: float | None = None, outputs: tuple[str, ...] | None = None,
                 resolution=None):
        self.C = np.array(C, dtype=float)
        self._s = np.array(noise_std, dtype=float)
        res = np.zeros(self.C.shape[0]) if resolution is None else np.array(resolution, dtype=float).reshape(-1)
        if res.shape != (self.C.shape[0],) or not np.all(np.isfinite(res)) or np.any(res < 0):
            raise InputError("resolution", resolution, f"must be {self.C.shape[0]} quantisation steps >= 0")
        self.resolution = tuple(float(v) for v in res)
        self._q = np.where(res > 0, res, 1.0)
        self._quantised = bool(np.any(res > 0))
        self._noisy = bool(np.any(self._s > 0))
        self._nq = self.C.shape[1]
        self._nblock = 2 * ((self.C.shape[0] + 1) // 2)
        self.noise_std = tuple(float(v) for v in self._s)
        self.rate = None if rate is None else float(rate)
        self.outputs = None if outputs is None else tuple(outputs)
        self._block_index: int | None = None
        self._block: np.ndarray | None = None
        self.reseed(seed)

    def reseed(self, seed: int) -> None:
        """Draw the noise from a new seed (an integer >= 0)."""
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InputError("seed", seed, "must be an integer >= 0")
        self.seed = int(seed)
        self._bits = np.random.Philox(key=2 * self.seed)
        self._state = self._bits.state
        self._block_index, self._block = None, None

    def _normals(self, raw: np.ndarray) -> np.ndarray:
        """Box-Muller normals from raw 64-bit draws, ``(n, nblock)`` -> ``(n, ny)``."""
        u = ((raw >> np.uint64(11)).astype(float) + 0.5) * 2.0 ** -53      # in (0, 1)
        h = self._nblock // 2
        r = np.sqrt(-2.0 * np.log(u[:, :h]))
        z = np.concatenate([r * np.cos(2.0 * np.pi * u[:, h:]), r * np.sin(2.0 * np.pi * u[:, h:])], axis=1)
        return z[:, :self.C.shape[0]]

    def noise(self, t: float) -> np.ndarray:
        """Standard normal draws of the sample at time ``t`` (s), one per output."""
        t = float(t)
        if self.rate is not None:
            x = t * self.rate
            k = int(round(x))
            if k >= 0 and abs(x - k) < 1e-6:
                b, j = divmod(k, self.BLOCK)
                block = self._block
                if b != self._block_index or block is None:
                    bits = np.random.Philox(key=2 * self.seed + 1)
                    bits.advance(b * self.BLOCK * self._nblock)
                    raw = bits.random_raw(self.BLOCK * self._nblock).reshape(self.BLOCK, self._nblock)
                    block = self._normals(raw)
                    self._block_index, self._block = b, block
                return block[j].copy()
        k = int(round(t * 1e9))
        st = self._state
        st["state"]["counter"][:] = (abs(k), int(k < 0), 0, 0)
        st["buffer_pos"] = 4
        self._bits.state = st
        return self._normals(self._bits.random_raw(self._nblock)[None])[0]

    def linear_schedule(self, times) -> dict:
        """The sensor over a run's samples, for the simulator's compiled loop: ``C`` (on the
        coordinates), ``noise`` (n, ny) in the outputs' units (the draws :meth:`__call__` adds at
        those times; None without noise) and ``resolution`` (ny)."""
        noise = None
        if self._noisy:
            noise = self._noise_over(np.asarray(times, dtype=float)) * self._s
        return {"C": self.C.copy(), "noise": noise, "resolution": np.asarray(self.resolution, dtype=float)}

    def _noise_over(self, times: np.ndarray) -> np.ndarray:
        """:meth:`noise` at each of ``times`` (s): the draws of samples on the rate's grid by whole
        blocks, any other time one by one."""
        out = np.empty((len(times), self.C.shape[0]))
        on = np.zeros(len(times), dtype=bool)
        if self.rate is not None:
            x = times * self.rate
            k = np.rint(x).astype(np.int64)
            on = (k >= 0) & (np.abs(x - k) < 1e-6)
            for b in np.unique(k[on] // self.BLOCK):
                bits = np.random.Philox(key=2 * self.seed + 1)
                bits.advance(int(b) * self.BLOCK * self._nblock)
                block = self._normals(bits.random_raw(self.BLOCK * self._nblock).reshape(self.BLOCK, self._nblock))
                sel = on & (k // self.BLOCK == b)
                out[sel] = block[k[sel] - b * self.BLOCK]
        for i in np.flatnonzero(~on):
            out[i] = self.noise(float(times[i]))
        return out

    def __call__(self, t, x) -> np.ndarray:
        y = self.C @ np.asarray(x, dtype=float)[:self._nq]
        if self._noisy:
            y = y + self._s * self.noise(t)
        if self._quantised:
            y = np.where(np.asarray(self.resolution) > 0, np.round(y / self._q) * self._q, y)
        return y


def _sensor_groups(sensors):
    groups = (sensors,) if isinstance(sensors, str) else tuple(sensors)
    if not groups or any(g not in OUTPUT_GROUPS for g in groups):
        raise InputError("sensors", sensors, f"must be a non-empty subset of {OUTPUT_GROUPS}")
    return groups


@dataclass(frozen=True, eq=False)
class Estimator:
    """A Kalman filter design for the linearised arm.

    Attributes
    ----------
    name : str
        ``"dlqe"`` (discrete, at ``rate``) or ``"lqe"`` (continuous).
    gain : ndarray, shape (nx, ny)
        The filter gain L of python-control's ``lqe`` / ``dlqe`` (predictor form for ``dlqe``).
    covariance : ndarray, shape (nx, nx)
        Steady-state error covariance P (prior, for the discrete filter).
    poles : ndarray
        Estimator poles E (z-plane for the discrete filter, 1/s otherwise).
    model : LinearModel
        The (sampled) model the filter was designed on; its outputs are the sensors.
    measurement_noise : ndarray, shape (ny,)
        Standard deviations of the sensors used for the design.
    rate : float
        Sample rate, Hz.
    arm : Arm
        The design model.
    """

    name: str
    gain: np.ndarray
    covariance: np.ndarray
    poles: np.ndarray
    model: Any
    measurement_noise: np.ndarray
    rate: float
    arm: Any
    success: bool = True
    status: str = "success"
    message: str = ""

    @property
    def lqe(self) -> tuple:
        """``(L, P, E)`` as returned by python-control."""
        return (self.gain, self.covariance, self.poles)

    @property
    def current_gain(self) -> np.ndarray:
        """Measurement-update gain ``M = P C^T (C P C^T + RN)^-1`` of the current-estimator form."""
        C = self.model.C
        S = C @ self.covariance @ C.T + np.diag(self.measurement_noise ** 2)
        return self.covariance @ C.T @ np.linalg.inv(S)

    @property
    def stable(self) -> bool:
        """True if the estimator error dynamics are asymptotically stable."""
        if self.model.dt is None:
            return bool(np.max(self.poles.real) < 0)
        return bool(np.max(np.abs(self.poles)) < 1)


def _process_noise(lm, pn, sn, dt, discrete):
    """(G, QN) of the process noise: torque noise pn (N m) on the inputs plus sn on every state."""
    nx = lm.A.shape[0]
    if discrete:
        QN = (pn ** 2) * dt * lm.B @ lm.B.T + (sn ** 2) * np.eye(nx)   # torque noise held over a sample
        return np.eye(nx), 0.5 * (QN + QN.T)
    G = np.hstack([lm.B, sn * np.eye(nx)]) if sn > 0 else lm.B
    ng = G.shape[1]
    QN = np.eye(ng)
    QN[:2, :2] *= pn ** 2
    return G, QN


def design_lqe(arm: Arm, *, theta=(0.0, 0.0), sensors=_SENSOR_GROUPS, process_noise: float = 0.05,
               state_noise: float = 1e-6, noise_std=DEFAULT_NOISE, discrete: bool = True,
               rate: float = DEFAULT_RATE) -> Estimator:
    """Kalman filter for the linearised arm (:func:`control.lqe` / :func:`control.dlqe`).

    Process noise: torque disturbances of standard deviation ``process_noise`` (N m) on both
    joints plus ``state_noise`` on every state (keeps the filter responsive to model error).

    Parameters
    ----------
    arm : Arm
        The arm.
    theta : (float, float)
        Configuration, rad.
    sensors : sequence of str
        Output groups measured (default joint encoders and root curvatures).
    process_noise, state_noise : float
        Standard deviations, N m and state units.
    noise_std : float or sequence
        Measurement noise standard deviations, one per measured signal.
    discrete : bool
        Design on the ZOH model at ``rate`` (default) or in continuous time.
    rate : float
        Sample rate, Hz.

    Returns
    -------
    Estimator

    Raises
    ------
    InputError
        If the sensors leave a mode unobservable (e.g. root curvature only: the shoulder
        angle is invisible).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> est = design_lqe(Arm.from_preset(), theta=(0.0, 0.5))
    >>> est.gain.shape, est.model.output_names, est.stable
    ((12, 4), ('theta1', 'theta2', 'kappa1', 'kappa2'), True)
    """
    import control as ct

    check_arm(arm)
    th = check_configuration(arm, theta)
    rate = _positive("rate", rate)
    groups = _sensor_groups(sensors)
    lm = linearize_matrices(arm, th, dt=1.0 / rate if discrete else None, outputs=groups)
    lmc = linearize_matrices(arm, th, outputs=groups)
    _check_observable(lmc.A, lmc.C, "sensors", list(groups))
    sv = np.maximum(_noise_vector(noise_std, lm.C.shape[0]), 1e-9)  # a noiseless channel still needs RN > 0
    pn = _positive("process_noise", process_noise)
    sn = float(state_noise)
    if not math.isfinite(sn) or sn < 0:
        raise InputError("state_noise", state_noise, "must be >= 0")
    dt = 1.0 / rate
    G, QN = _process_noise(lm, pn, sn, dt, discrete)
    if discrete:
        L, P, E = ct.dlqe(lm.A, G, lm.C, QN, np.diag(sv ** 2))
    else:
        L, P, E = ct.lqe(lm.A, G, lm.C, QN, np.diag(sv ** 2) * dt)
    return Estimator(name="dlqe" if discrete else "lqe", gain=np.asarray(L), covariance=np.asarray(P),
                     poles=np.asarray(E), model=lm, measurement_noise=sv, rate=rate, arm=arm,
                     message=f"{', '.join(groups)} sensors")


def _lqg_matrices(K, M, Ad, Bd, C):
    """Closed loop of plant and current estimator, states (x, xpred); and the loop at the plant input."""
    nx = Ad.shape[0]
    I = np.eye(nx)
    MC = M @ C
    Ku_x, Ku_p = -K @ MC, -K @ (I - MC)          # u = Ku_x x + Ku_p xp + K Nx r
    Acl = np.block([[Ad + Bd @ Ku_x, Bd @ Ku_p],
                    [Ad @ MC + Bd @ Ku_x, Ad @ (I - MC) + Bd @ Ku_p]])
    # broken at the plant input: the plant gets v, the estimator is fed the commanded u
    Aloop = np.block([[Ad, np.zeros((nx, nx))], [Ad @ MC + Bd @ Ku_x, Ad @ (I - MC) + Bd @ Ku_p]])
    Bloop = np.vstack([Bd, np.zeros((nx, Bd.shape[1]))])
    Cloop = -np.hstack([Ku_x, Ku_p])
    return Acl, (Ku_x, Ku_p), LoopModel(A=Aloop, B=Bloop, C=Cloop, dt=0.0)


#: Process-noise levels (N m) tried by the default LQG, smallest first.
PROCESS_NOISE_LEVELS = (0.05, 0.15, 0.5, 1.5, 5.0)


def _lqg_spillover(refined, K, M, Ad, Bd, C):
    """Spectral radius of the model with one more mode per link under the LQG controller, whose
    sensors see the design model's coordinates (the modal projection)."""
    A, B, index = refined
    n, nf = Ad.shape[0], A.shape[0]
    P = np.zeros((n, nf))
    P[np.arange(n), index] = 1.0
    MC, MCy = M @ C, M @ C @ P
    Ku_x, Ku_p = -K @ MCy, -K @ (np.eye(n) - MC)
    Acl = np.block([[A + B @ Ku_x, B @ Ku_p], [Ad @ MCy + Bd @ Ku_x, Ad @ (np.eye(n) - MC) + Bd @ Ku_p]])
    return float(np.max(np.abs(np.linalg.eigvals(Acl))))


def _robust_estimator(arm, th, K, process_noise, state_noise, noise_std, rate):
    """The Kalman filter of the given process noise, or by rule the smallest level of
    :data:`PROCESS_NOISE_LEVELS` whose LQG loop does not destabilise the model with one more mode
    per link (a larger process noise makes the filter follow the encoders, as in loop-transfer
    recovery, and keeps the feedback close to the robust full-state LQR)."""
    from flexcontrol.design.base import SPILLOVER_RADIUS, refined_model

    levels = PROCESS_NOISE_LEVELS if process_noise is None else (process_noise,)
    refined = refined_model(arm, th, rate) if process_noise is None else None
    for pn in levels:
        est = design_lqe(arm, theta=th, process_noise=pn, state_noise=state_noise, noise_std=noise_std,
                         discrete=True, rate=rate)
        lm = est.model
        if refined is None or _lqg_spillover(refined, K, est.current_gain, lm.A, lm.B, lm.C) < SPILLOVER_RADIUS:
            return est, pn
    return est, pn


def design_lqg(arm: Arm, *, theta_ref=(0.0, 0.0), theta=None, Q=None, R=None,
               process_noise: float | None = None, state_noise: float = 1e-6, noise_std=DEFAULT_NOISE,
               seed: int = 0, transition="auto", rate: float = DEFAULT_RATE) -> Design:
    """LQG output feedback from joint encoders and root strain gauges, discrete at ``rate``.

    Under gravity (``parameters.gravity``) the filter and the regulator work on deviations from
    the deflected equilibrium at ``theta`` (:meth:`~flexcontrol.model.arm.Arm.equilibrium`),
    the filter driven by the applied torque less its holding torques, and the controller adds
    the holding torques at ``theta_ref`` as a feedforward (:class:`LQGController`): at rest at
    the target the estimate is the equilibrium and the feedback vanishes.

    A discrete LQR (as :func:`design_lqr` with ``discrete=True``) acts on the estimate of a
    discrete Kalman filter (:func:`design_lqe`); the controller consumes
    ``y = (theta1, theta2, kappa1, kappa2)`` from :func:`measurement_model` (returned as
    :attr:`Design.sensor`, with the same noise level and ``seed``). ``transition`` moves the
    set-point as in :func:`design_lqr`. ``process_noise`` (N m) defaults to a rule
    (:data:`PROCESS_NOISE_LEVELS`, the first that survives one more mode per link).

    Returns
    -------
    Design
        ``lqr = (K, S, E)``, ``estimator = (L, P, E)``; the closed loop has the plant states and
        the predicted estimates as states (separation principle: its poles are the regulator's
        and the estimator's).

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> d = design_lqg(Arm.from_preset(), theta_ref=(0.5, 0.5))
    >>> d.stable, d.closed_loop.nstates
    (True, 24)
    """
    import control as ct

    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    dt = 1.0 / rate
    reg = design_lqr(arm, theta_ref=th_ref, theta=th, Q=Q, R=R, discrete=True, rate=rate)
    K = reg.gain
    est, process_noise = _robust_estimator(arm, th, K, process_noise, state_noise, noise_std, rate)
    lm = est.model
    M = est.current_gain
    nx = lm.A.shape[0]
    x_ref = _x_ref(arm, th_ref)
    tr = resolve_transition(arm, th, transition, gain=K, rate=rate)
    hold = _u_ff(arm, th_ref)       # None without gravity
    ctrl = LQGController(K=K, M=M, Ad=lm.A, Bd=lm.B, C=lm.C, x_lin=lm.x, y_lin=lm.y, x_ref=x_ref, transition=tr,
                         u_lin=None if hold is None else lm.u, u_ff=hold)
    Acl, (Ku_x, Ku_p), loop = _lqg_matrices(K, M, lm.A, lm.B, lm.C)
    loop = LoopModel(A=loop.A, B=loop.B, C=loop.C, dt=dt)
    Nx = np.eye(nx, 2)
    Br = np.vstack([lm.B @ K @ Nx, lm.B @ K @ Nx])
    lmall = linearize_matrices(arm, th, dt=dt)
    Cy = np.hstack([lmall.C, np.zeros((lmall.C.shape[0], nx))])
    cl = ct.ss(Acl, Br, np.vstack([Cy, np.hstack([Ku_x, Ku_p])]), np.vstack([np.zeros((Cy.shape[0], 2)), K @ Nx]),
               dt=dt, states=list(lmall.state_names) + [f"{n}_est" for n in lmall.state_names],
               inputs=["theta1_ref", "theta2_ref"], outputs=list(lmall.output_names) + ["u_tau1", "u_tau2"])
    poles = np.linalg.eigvals(Acl)
    sensor = measurement_model(arm, noise_std=noise_std, seed=seed, rate=rate)
    info = dict(reg.info, transition_s=None if tr is None else tr.total_time, process_noise=process_noise, state_noise=state_noise,
                noise_std=list(_noise_vector(noise_std, 4)), seed=seed, sensors=list(_SENSOR_GROUPS))
    return Design(name="lqg", controller=ctrl, gain=K, closed_loop=cl, poles=poles, sampled_poles=poles,
                  theta=th, x_ref=x_ref, rate=rate, lqr=reg.lqr, estimator=est.lqe, sensor=sensor,
                  info=info, arm=arm, loop=loop)
