"""A frequency-domain start for the grey-box fit: FRF, modal fit, and the arm that matches it.

Three steps, each cheap next to one simulation of the fit:

1. **FRF.** The H1 estimate of the two-input frequency response from the joint torques to the
   measured outputs (joint angles, and the root curvatures when the record has them), from
   Welch cross-spectra (Hann window, half overlap): ``H(f) = G_yu(f) G_uu(f)^-T`` with
   ``G_ab[i, j] = E[conj(A_i) B_j]`` (:func:`scipy.signal.csd`); the two inputs may be
   correlated. The multiple coherence of output ``k``,
   ``gamma_k^2 = (H G_uu^T H^H)_kk / G_yy,k``, says which part of its power the torques explain.
   The joint-angle rows are used as accelerances ``-(2 pi f)^2 H`` (flat between resonances).
2. **Modes.** The mode indicator is the largest singular value of the FRF with each output row
   divided by that output's RMS and each input column multiplied by that torque's RMS (a
   complex mode indicator, free of the antiresonances of single entries); its peaks in the
   excitation band are the lightly damped free-joint modes. Each peak is fitted, over the
   points between its neighbouring minima (within 25 % of its frequency), with one
   second-order mode common to all entries plus a constant per entry,
   ``H_e(w) ~ R_e / (w_k^2 - w^2 + 2 j zeta_k w_k w) + C_e``, the residues by linear least
   squares inside a nonlinear least squares on ``(log w_k, log zeta_k)`` weighted by the
   coherence. A Hann-windowed segment of length ``T`` smears a resonance over about
   ``1.5 / T`` Hz (its noise bandwidth), so a damping ratio below
   ``ZETA_RESOLUTION * 1.5 / (2 T f_k)`` is not resolved and is not used.
3. **Start values.** The start arm, linearised about the record's median elbow angle, has
   free-joint natural frequencies ``f_m(p)`` (:func:`flexcontrol.linear.modal.modal_analysis`,
   joints pinned). With masses fixed, every frequency scales as ``sqrt(EI)`` of the links it
   bends; the fitted frequencies give ``log EI1, log EI2`` (and ``log m_payload`` with three or
   more modes: the second mode of the benchmark arm moves with the payload and link-2 EI, the
   third with link-2 EI alone) by least squares on ``log f_m(p) - log f_k``. Each fitted mode
   is assigned to one model mode, in ascending order; among the order-preserving assignments,
   the one with the smallest residual is kept. The damping start is the fitted ratio of the
   best-resolved mode.

A record too short for the FRF, without excitation, or without a resonance in its band raises
:class:`~flexcontrol.errors.InputError` with one line saying why (:func:`identify` then starts
from the arm, with a warning that says so).

Examples
--------
A record of the benchmark arm with 1 % modal damping (an undamped arm's resonances are lines
narrower than any window resolves: such a record is refused, "no resonance peak"):

>>> import dataclasses
>>> import numpy as np
>>> from flexcontrol import Arm, ArmParameters, simulate
>>> from flexcontrol.linear.modal import modal_analysis
>>> from flexcontrol.identify import design_excitation, held, JointRecord
>>> p = ArmParameters.from_preset()
>>> damped = {k: dataclasses.replace(getattr(p, k), damping=(0.01, 0.01)) for k in ("link1", "link2")}
>>> arm = Arm(dataclasses.replace(p, **damped))
>>> exc = design_excitation(arm, 20.0)
>>> tr = simulate(arm, np.zeros(6), duration=20.0 - exc.step, torque=held(exc.t, exc.u), dt=exc.step)
>>> fs = frf_start(JointRecord(tr.t, tr.q[:, :2], tr.u), arm)
>>> f1 = modal_analysis(arm, [0.0]).frequencies_hz[0, 0]
>>> bool(np.min(np.abs(fs.modes_hz / f1 - 1)) < 0.03)
True
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.identify.data import JointRecord
from flexcontrol.identify.excitation import excitation_band
from flexcontrol.identify.unknowns import DAMPING_BOUNDS, FACTOR_BOUNDS

__all__ = ["FrequencyStart", "frf_start", "frf_estimate", "SEGMENT_PERIODS", "MIN_SEGMENT_PERIODS",
           "MIN_COHERENCE", "ZETA_RESOLUTION"]

#: Welch segment length in periods of the start arm's lowest free-joint mode (a resolution of
#: an eighth of that frequency separates it from the next mode of the benchmark arm, 1.9 times
#: higher, by seven bins).
SEGMENT_PERIODS = 16.0
#: Shortest segment accepted, periods of the lowest mode (a quarter of its frequency per bin).
MIN_SEGMENT_PERIODS = 4.0
#: Fewest segments averaged (half overlap): the 2 x 2 input spectrum needs averages to be invertible.
MIN_SEGMENTS = 3
#: Median multiple coherence in the band below which the record is not excited enough.
MIN_COHERENCE = 0.5
#: A peak must stand this factor above the indicator's minima on both sides.
PEAK_PROMINENCE = 1.5
#: A fitted damping ratio within this multiple of the window's smearing is not resolved.
ZETA_RESOLUTION = 2.0
#: A torque is excited at a bin whose auto-spectrum is within this fraction of its largest value
#: within ENVELOPE (relative frequency) of the bin.
EXCITED = 0.1
ENVELOPE = 0.1
#: Smallest normalised determinant of the 2 x 2 torque spectrum for the two-input estimate.
MIN_RCOND = 1e-2
#: A fitted peak narrower than this fraction of the window's smearing (half-power width
#: ``1.5 / T`` Hz) is an artefact (a line between sparse multisine lines), not a mode.
MIN_WIDTH = 0.5
#: Half-width of a peak's fitting window, fraction of its frequency.
PEAK_WINDOW = 0.25
#: Damping ratio of the linear model compared with the measured FRF when choosing the assignment
#: (broad enough that the Welch smearing of the measured peaks is not a mismatch).
MISFIT_DAMPING = 0.02
#: Most resonance peaks (the most prominent) tried in the assignment to the model's modes.
MAX_CANDIDATES = 5
#: Weight of the pull towards the start arm in the frequency match, per unit of log parameter:
#: it decides between assignments that fit equally (two modes, two unknowns) and moves an
#: estimate 1.5 times off its start by about (PRIOR / 0.5)^2 log 1.5, 0.06 %.
PRIOR = 0.02


@dataclass(frozen=True, eq=False)
class FrequencyStart:
    """The frequency-domain start of :func:`frf_start`.

    Attributes
    ----------
    frequency_hz : ndarray, shape (nf,)
        Frequencies of the FRF in the excitation band, Hz.
    frf : ndarray, shape (nf, ny, 2), complex
        H1 estimate, torque to output: rad/(N m) for the joint angles, 1/(m N m) for curvatures.
    coherence : ndarray, shape (nf, ny)
        Multiple coherence of each output (0 to 1).
    valid : ndarray of bool, shape (nf, 2)
        Columns of ``frf`` estimated at each frequency (:func:`frf_estimate`).
    outputs : tuple of str
        Output names (``theta1, theta2[, kappa1, kappa2]``).
    indicator : ndarray, shape (nf,)
        Mode indicator (dimensionless; see the module docstring).
    modes_hz, damping : ndarray, shape (k,)
        Fitted modes: natural frequency, Hz, and damping ratio.
    resolved : ndarray of bool, shape (k,)
        Whether each fitted damping ratio is above the window's smearing.
    model_hz : ndarray
        The start arm's free-joint frequencies, Hz, and ``matched`` the index of the model mode
        each fitted mode was assigned to.
    fitted_hz : ndarray, shape (k,)
        The matched frequencies of the arm with the start values, Hz.
    start : dict
        Start value per unknown (names of :mod:`flexcontrol.identify.unknowns`).
    segment_s : float
        Welch segment length, s.
    """

    frequency_hz: np.ndarray
    frf: np.ndarray
    coherence: np.ndarray
    valid: np.ndarray
    outputs: tuple
    indicator: np.ndarray
    modes_hz: np.ndarray
    damping: np.ndarray
    resolved: np.ndarray
    model_hz: np.ndarray
    matched: tuple
    fitted_hz: np.ndarray
    start: dict
    segment_s: float
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The modal fit and the start values as plain data (for JSON; no FRF arrays)."""
        return {"modes_hz": self.modes_hz.tolist(), "damping": self.damping.tolist(),
                "damping_resolved": self.resolved.tolist(), "model_hz": self.model_hz.tolist(),
                "matched": list(self.matched), "fitted_hz": self.fitted_hz.tolist(), "start": dict(self.start),
                "segment_s": self.segment_s, "median_coherence": float(np.median(self.coherence)), **self.info}


def _outputs(record: JointRecord) -> tuple[np.ndarray, tuple[str, ...]]:
    if record.kappa is None:
        return np.asarray(record.theta), ("theta1", "theta2")
    return np.column_stack([record.theta, record.kappa]), ("theta1", "theta2", "kappa1", "kappa2")


def _excited(g: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Bins where a torque auto-spectrum ``g`` (nf,) is within :data:`EXCITED` of its largest value
    within :data:`ENVELOPE` of the bin's frequency (near a line of a multisine)."""
    out = np.zeros(len(f), bool)
    for i, fi in enumerate(f):
        near = np.abs(f - fi) <= ENVELOPE * fi
        out[i] = g[i] > 0 and g[i] >= EXCITED * np.max(g[near])
    return out


def frf_estimate(record: JointRecord, segment_s: float):
    """H1 FRF and multiple coherence of ``record`` (module docstring, step 1).

    Where both torques are excited the two-input H1 estimate is used; where only one is (the
    interleaved lines of a sparse multisine), that torque's column is ``G_yu,j / G_uu,jj`` with
    the other torque as uncorrelated input noise, and its ordinary coherence; the other column
    is marked invalid (zero, ``valid`` False).

    Parameters
    ----------
    record : JointRecord
        The record.
    segment_s : float
        Welch segment length, s.

    Returns
    -------
    f : ndarray, shape (nf,)
        Frequencies, Hz.
    H : ndarray, shape (nf, ny, 2)
        FRF, output units per N m (zero where not valid).
    coherence : ndarray, shape (nf, ny)
    valid : ndarray of bool, shape (nf, 2)
        Columns of H estimated at each frequency.
    """
    from scipy.signal import csd

    y, _ = _outputs(record)
    u = np.asarray(record.u)
    fs, nper = 1.0 / record.step, int(round(segment_s / record.step))
    kw = dict(fs=fs, window="hann", nperseg=nper, noverlap=nper // 2, detrend="constant", axis=0)
    ny = y.shape[1]
    Guu = np.empty((nper // 2 + 1, 2, 2), complex)
    Gyu = np.empty((nper // 2 + 1, ny, 2), complex)
    for i, j in itertools.product(range(2), range(2)):
        f, Guu[:, i, j] = csd(u[:, i], u[:, j], **kw)
    for k, j in itertools.product(range(ny), range(2)):
        _, Gyu[:, k, j] = csd(u[:, j], y[:, k], **kw)
    _, gyy = csd(y, y, **kw)
    gyy = np.maximum(gyy.real, 1e-300)
    g = np.stack([Guu[:, 0, 0].real, Guu[:, 1, 1].real], axis=1)
    exc = np.stack([_excited(g[:, j], f) for j in range(2)], axis=1)
    det = (Guu[:, 0, 0] * Guu[:, 1, 1] - Guu[:, 0, 1] * Guu[:, 1, 0]).real
    both = exc.all(axis=1) & (det > MIN_RCOND * g[:, 0] * g[:, 1])
    H, coh = np.zeros_like(Gyu), np.zeros((len(f), ny))
    H[both] = np.linalg.solve(Guu[both], np.transpose(Gyu[both], (0, 2, 1))).transpose(0, 2, 1)   # H^T = G_uu^-1 G_yu^T
    coh[both] = np.einsum("fki,fji,fkj->fk", H[both], Guu[both], np.conj(H[both])).real / gyy[both]
    valid = np.repeat(both[:, None], 2, axis=1)
    for j in range(2):
        one = exc[:, j] & ~both & (g[:, j] > g[:, 1 - j])
        H[one, :, j] = Gyu[one, :, j] / g[one, j:j + 1]
        coh[one] = np.abs(Gyu[one, :, j]) ** 2 / (g[one, j:j + 1] * gyy[one])
        valid[one, j] = True
    return f, H, np.clip(coh, 0.0, 1.0), valid


def _segment(record: JointRecord, f1: float) -> float:
    """Welch segment length, s: :data:`SEGMENT_PERIODS` periods of ``f1`` or shorter, down to
    :data:`MIN_SEGMENT_PERIODS`, with :data:`MIN_SEGMENTS` half-overlapping segments."""
    need = MIN_SEGMENT_PERIODS / f1 * (MIN_SEGMENTS + 1) / 2
    if record.duration < need:
        raise InputError(f"{record.source} duration", f"{record.duration:.3g} s",
                         f"is too short for the FRF start: needs {need:.3g} s ({MIN_SEGMENTS} half-overlapping "
                         f"segments of {MIN_SEGMENT_PERIODS:g} periods of the start arm's {f1:.3g} Hz mode)")
    return min(SEGMENT_PERIODS / f1, 2 * record.duration / (MIN_SEGMENTS + 1))


def _indicator(H: np.ndarray, f: np.ndarray, u: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mode indicator: the largest norm of a valid column of the scaled FRF (angle rows as
    accelerances, columns times the torque RMS, each entry over its median magnitude), and the
    scaled FRF."""
    G = H.copy()
    G[:, :2, :] *= -(2 * np.pi * f[:, None, None]) ** 2
    G = G * np.std(u, axis=0)[None, None, :]
    for j in range(2):
        scale = np.median(np.abs(G[valid[:, j], :, j]), axis=0) if valid[:, j].any() else np.ones(G.shape[1])
        G[:, :, j] /= np.maximum(scale, 1e-300)[None, :]
    norms = np.where(valid, np.sqrt(np.sum(np.abs(G) ** 2, axis=1)), 0.0)
    return norms.max(axis=1), G


def _peaks(ind: np.ndarray) -> list[tuple[int, int, int, float]]:
    """Peaks of an indicator: (low, peak, high) indices and prominence (a factor)."""
    from scipy.signal import find_peaks

    logi = np.log(np.maximum(ind, 1e-300))
    idx, props = find_peaks(logi, prominence=math.log(PEAK_PROMINENCE))
    return [(int(lo), int(k), int(hi), float(math.exp(pr))) for k, lo, hi, pr in
            zip(idx, props["left_bases"], props["right_bases"], props["prominences"])]


def _fit_mode(f: np.ndarray, G: np.ndarray, w: np.ndarray, k: int) -> tuple[float, float]:
    """One common second-order mode (Hz, damping ratio) on the points ``f``, entries ``G`` (nf, ne)
    and weights ``w`` (nf, ne), starting at the peak ``f[k]``."""
    from scipy.optimize import least_squares

    om = 2 * np.pi * f
    sw = np.sqrt(w)

    def res(x):
        wk, z = math.exp(x[0]), math.exp(x[1])
        basis = np.column_stack([1.0 / (wk ** 2 - om ** 2 + 2j * z * wk * om), np.ones_like(om)])
        out = []
        for e in range(G.shape[1]):
            A = basis * sw[:, e:e + 1]
            b = G[:, e] * sw[:, e]
            c = np.linalg.lstsq(A, b, rcond=None)[0]
            r = A @ c - b
            out += [r.real, r.imag]
        return np.concatenate(out)

    best = None
    for z0 in (0.005, 0.02, 0.08):
        sol = least_squares(res, [math.log(om[k]), math.log(z0)], method="lm", xtol=1e-10)
        if best is None or sol.cost < best.cost:
            best = sol
    return math.exp(best.x[0]) / (2 * np.pi), math.exp(best.x[1])


def _params(base, x, names):
    import dataclasses

    p = base
    for name, xi in zip(names, x):
        obj, _, attr = name.partition(".")
        p = dataclasses.replace(p, **{obj: dataclasses.replace(getattr(p, obj), **{attr: getattr(getattr(
            base, obj), attr) * math.exp(xi)})})
    return p


def _model_hz(arm, p, theta2: float) -> np.ndarray:
    from flexcontrol.linear.modal import modal_analysis
    from flexcontrol.model.arm import Arm

    return np.asarray(modal_analysis(Arm(p, model=arm.model), [theta2]).frequencies_hz[0], dtype=float)


def model_frf(arm, f, theta2: float = 0.0, *, curvature: bool = False) -> np.ndarray:
    """FRF of ``arm`` linearised at rest at ``(0, theta2)``: ``C (K - w^2 B + j w D)^-1 S``,
    shape (nf, ny, 2), torque to joint angles (rad/(N m)) and root curvatures (1/(m N m))."""
    from flexcontrol.linear.system import root_curvature_matrix

    q = np.zeros(arm.nq)
    q[1] = theta2
    M, K, D, S = arm.mass_matrix(q), arm.stiffness_matrix, arm.damping_matrix, np.asarray(arm.input_matrix)
    C = np.eye(2, arm.nq) if not curvature else np.vstack([np.eye(2, arm.nq), root_curvature_matrix(arm)])
    w = 2 * np.pi * np.asarray(f, dtype=float)
    Z = K[None] - w[:, None, None] ** 2 * M[None] + 1j * w[:, None, None] * D[None]
    return C[None] @ np.linalg.solve(Z, np.broadcast_to(S, (len(w),) + S.shape).astype(complex))


def _misfit(arm, p, fs, Hm, w, theta2, curvature) -> float:
    """Coherence-weighted mean squared log-magnitude error of the linear model's FRF."""
    from flexcontrol.model.arm import Arm

    Hp = model_frf(Arm(p, model=arm.model), fs, theta2, curvature=curvature)
    e = np.log(np.maximum(np.abs(Hp), 1e-300) / np.maximum(np.abs(Hm), 1e-300))
    return float(np.sum(w * e ** 2) / max(np.sum(w), 1e-300))


def _solve(arm, modes_hz, model_idx, theta2, names):
    """Scaled start values matching ``modes_hz`` to the model modes ``model_idx``."""
    from scipy.optimize import least_squares

    base, lo, hi = arm.parameters, math.log(FACTOR_BOUNDS[0]), math.log(FACTOR_BOUNDS[1])
    if len(modes_hz) == 1:   # one mode: one factor on both links (every frequency scales with sqrt(EI))
        s0 = float(np.clip(2 * math.log(modes_hz[0] / _model_hz(arm, base, theta2)[model_idx[0]]), lo, hi))
        return np.array([s0, s0])

    def res(x):
        return np.concatenate([np.log(_model_hz(arm, _params(base, x, names), theta2)[model_idx] / modes_hz),
                               PRIOR * x])

    x0 = np.zeros(len(names))
    x0[:2] = 2 * np.mean(np.log(modes_hz / _model_hz(arm, base, theta2)[model_idx]))
    return least_squares(res, np.clip(x0, lo + 1e-6, hi - 1e-6), bounds=(lo, hi), xtol=1e-10).x


def _match(arm, modes, model_hz, theta2, frf):
    """The assignment of fitted modes to model modes whose start values give the linear FRF
    closest to the measured one (module docstring, step 3)."""
    fs, Hm, w, curvature = frf
    top = sorted(sorted(modes, key=lambda m: -m[2])[:MAX_CANDIDATES])
    inband = int(np.count_nonzero(model_hz <= fs[-1] * 1.05))
    best = None
    for k in range(min(len(top), inband, 3), 0, -1):
        names = ["link1.flexural_rigidity", "link2.flexural_rigidity"] + (["payload.mass"] if k >= 3 else [])
        for sub in itertools.combinations(range(len(top)), k):
            fk = np.array([top[i][0] for i in sub])
            for pick in itertools.combinations(range(inband), k):
                x = _solve(arm, fk, list(pick), theta2, names)
                cost = _misfit(arm, _params(arm.parameters, x, names), fs, Hm, w, theta2, curvature)
                if best is None or cost < best[0]:
                    best = (cost, x, names[:len(x)], sub, pick)
        if best is not None and k >= 2:
            break
    if best is None:
        raise InputError("frf modes_hz", [round(m[0], 3) for m in modes], "match no mode of the start arm")
    cost, x, names, sub, pick = best
    return dict(zip(names, x)), [top[i] for i in sub], pick, cost


def _modes(f, H, coh, valid, u, segment_s):
    """Fitted modes (Hz, damping ratio, prominence) of the peaks of each torque column's
    indicator, on that column's valid points; a peak within a tenth of PEAK_WINDOW of a more
    prominent one is the same mode."""
    _, G = _indicator(H, f, u, valid)
    found = []
    for j in range(2):
        cols = np.flatnonzero(valid[:, j])
        ind = np.sqrt(np.sum(np.abs(G[cols, :, j]) ** 2, axis=1))
        for lo, k, hi, prom in _peaks(ind):
            sel = cols[lo:hi + 1]
            sel = sel[np.abs(f[sel] / f[cols[k]] - 1) <= PEAK_WINDOW]
            if len(sel) < 5:   # a pole and a constant per entry need points on both flanks
                continue
            w = coh[sel][:, :, None] * valid[sel][:, None, :]
            fk, zk = _fit_mode(f[sel], G[sel].reshape(len(sel), -1), w.reshape(len(sel), -1),
                               int(np.argmin(np.abs(f[sel] - f[cols[k]]))))
            narrow = zk < MIN_WIDTH * 1.5 / (2 * segment_s * fk)   # narrower than the window: not a mode
            if abs(fk / f[cols[k]] - 1) <= PEAK_WINDOW / 2 and math.isfinite(zk) and not narrow:
                found.append((fk, zk, prom))
    out = []
    for m in sorted(found, key=lambda m: -m[2]):
        if all(abs(m[0] / o[0] - 1) > PEAK_WINDOW / 10 for o in out):
            out.append(m)
    return sorted(out)


def frf_start(record: JointRecord, arm, *, damping: str = "all") -> FrequencyStart:
    """FRF, modal fit and start values of EI per link, payload mass and damping (module docstring).

    Parameters
    ----------
    record : JointRecord
        Joint angles (rad), torques (N m) and, if present, root curvatures (1/m).
    arm : Arm
        The start arm (its model predicts the modes; its other parameters are kept).
    damping : {"all", "per-link"}
        Damping unknown(s) the start is given for (per-link: the same ratio for both links).

    Returns
    -------
    FrequencyStart

    Raises
    ------
    InputError
        If the record is too short, carries too little excitation, or shows no resonance that
        matches a mode of the start arm (one line saying which).
    """
    if not isinstance(record, JointRecord):
        raise InputError("record", type(record).__name__, "must be a JointRecord")
    theta2 = float(np.clip(np.median(record.theta[:, 1]), *arm.parameters.limits.theta2))
    model_hz = _model_hz(arm, arm.parameters, theta2)
    seg = _segment(record, float(model_hz[0]))
    band = excitation_band(arm)
    f, H, coh, valid = frf_estimate(record, seg)
    inb = (f >= band[0]) & (f <= band[1]) & (f > 0) & valid.any(axis=1)
    if np.count_nonzero(inb) < 10 or np.std(record.u) == 0:
        raise InputError(f"{record.source} u", "no torque power in the band",
                         f"must excite {band[0]:.3g}-{band[1]:.3g} Hz for the FRF start")
    f, H, coh, valid = f[inb], H[inb], coh[inb], valid[inb]
    med = float(np.median(coh))
    if not med >= MIN_COHERENCE:
        raise InputError(f"{record.source} coherence", round(med, 3), f"is below {MIN_COHERENCE} in the band (too "
                                                                     "little excitation or too much noise for the FRF start)")
    modes = _modes(f, H, coh, valid, np.asarray(record.u), seg)
    if not modes:
        raise InputError(f"{record.source} frf", "no resonance peak", f"was found in {band[0]:.3g}-{band[1]:.3g} Hz")
    w = coh[:, :, None] * valid[:, None, :]
    xs, used, idx, cost = _match(_with_damping(arm, MISFIT_DAMPING), modes, model_hz, theta2,
                                 (f, H, w, record.kappa is not None))
    fk, zk = np.array([m[0] for m in used]), np.array([m[1] for m in used])
    resolved = zk > ZETA_RESOLUTION * 1.5 / (2 * seg * fk)
    start = {n: getattr(getattr(arm.parameters, n.partition(".")[0]), n.partition(".")[2]) * math.exp(v)
             for n, v in xs.items()}
    fitted = _model_hz(arm, _params(arm.parameters, list(xs.values()), list(xs)), theta2)[list(idx)]
    if np.any(resolved):
        z = float(np.clip(zk[resolved][np.argmax((zk * seg * fk)[resolved])], *DAMPING_BOUNDS))
        start.update({"damping": z} if damping != "per-link" else {"damping.link1": z, "damping.link2": z})
    ind, _ = _indicator(H, f, np.asarray(record.u), valid)
    return FrequencyStart(f, H, coh, valid, tuple(_outputs(record)[1]), ind, fk, zk, resolved, model_hz,
                          tuple(int(i) for i in idx), fitted, start, seg,
                          {"theta2_rad": theta2, "band_hz": [float(band[0]), float(band[1])],
                           "peaks_hz": [round(m[0], 4) for m in modes], "frf_misfit": cost})


def _with_damping(arm, zeta: float):
    from flexcontrol.identify.unknowns import _set_damping
    from flexcontrol.model.arm import Arm

    return Arm(_set_damping(arm.parameters, zeta), model=arm.model)
