"""Pole placement on the sampled model.

Two ways:

* given poles (``poles=``, or ``rigid=`` / ``flexible=`` through :func:`placement_poles`): full
  placement with :func:`control.place`, at ``z = exp(p / rate)``. Asking damping of a mode the
  torques barely reach costs very large gains; the caller's responsibility;
* by rule (default): the loop of the tuned joint PD (:func:`~flexcontrol.design.pd.design_pd`) is
  the start, and only the modes it controls (rigid and controllable flexible ones, see
  :func:`~flexcontrol.linear.modal.modal_controllability`, below 5 % of the sample rate) are
  moved, by partial (modal) pole placement on their left invariant subspace: their natural
  frequency is multiplied by a speed-up factor and their damping ratio raised to 0.7; every other
  pole stays exactly where the PD put it. The largest speed-up of (1.5, 1.25, 1.0) whose gains stay
  within three times the default LQR's and that passes the robustness checks (one sample of
  delay, torque factors 1.5 and 2, phase margins of 30 deg, no spillover instability on the
  model with one more mode per link) is kept.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.design.placement import design_place
>>> d = design_place(Arm.from_preset(), theta_ref=(0.5, 0.5))
>>> d.stable, d.info["rule"]
(True, 'partial')
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from flexcontrol.design.base import DEFAULT_RATE, Design, _setup, _static_design
from flexcontrol.design.setpoint import resolve_transition
from flexcontrol.errors import InputError
from flexcontrol.linear.modal import modal_analysis
from flexcontrol.linear.system import check_arm, check_configuration, linearize_matrices
from flexcontrol.model.arm import Arm

__all__ = ["placement_poles", "design_place", "partial_placement"]

#: Speed-up factors tried, largest first, for the moved modes' natural frequencies.
SPEEDUPS = (1.5, 1.25, 1.0)
#: Damping ratio asked of the moved modes.
MOVED_DAMPING = 0.7
#: Largest gain entry allowed, as a multiple of the default LQR's largest.
GAIN_BOUND = 3.0
#: Only modes below this fraction of the sample rate are moved (a sampled loop reshapes the
#: dynamics well below a tenth of Nyquist; faster ones keep the PD's damping).
MOVE_BANDWIDTH = 0.05


def placement_poles(arm: Arm, theta=(0.0, 0.0), *, rigid=((2.0, 0.7), (3.0, 0.7)), flexible=(0.2, 0.1, 0.02, 0.02)):
    """Desired closed-loop poles from natural frequencies and damping ratios per mode.

    Parameters
    ----------
    arm : Arm
        The arm.
    theta : (float, float)
        Configuration, rad (the open-loop flexible frequencies are taken there).
    rigid : sequence of (wn, zeta)
        One (natural frequency rad/s, damping ratio) per rigid (joint) mode.
    flexible : float, sequence of float or sequence of (wn, zeta)
        One damping ratio for every flexible mode, or one per mode, applied at the open-loop
        (pinned) frequencies; or one (wn rad/s, zeta) per flexible mode.

    Returns
    -------
    ndarray, shape (2 nq,)
        Poles, 1/s, in conjugate pairs.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> p = placement_poles(Arm.from_preset(), (0.0, 0.5))
    >>> p.shape, bool(p.real.max() < 0)
    ((12,), True)
    """
    check_arm(arm)
    th = check_configuration(arm, theta)
    nf = arm.nq - 2

    def pair(name, wz):
        try:
            wn, z = (float(v) for v in wz)
        except (TypeError, ValueError):
            raise InputError(name, wz, "must be a pair (wn rad/s, zeta)") from None
        if not (math.isfinite(wn) and wn > 0) or not (math.isfinite(z) and z > 0):
            raise InputError(name, wz, "must have wn > 0 rad/s and zeta > 0 (stable poles)")
        if z < 1:
            s = complex(-z * wn, wn * math.sqrt(1 - z * z))
            return [s, s.conjugate()]
        r = wn * math.sqrt(z * z - 1)
        return [complex(-z * wn + r), complex(-z * wn - r)]

    rigid = list(rigid)
    if len(rigid) != 2:
        raise InputError("rigid", rigid, "must give (wn, zeta) for each of the 2 rigid modes")
    poles = []
    for i, wz in enumerate(rigid):
        poles += pair(f"rigid[{i}]", wz)
    if isinstance(flexible, (int, float)) and not isinstance(flexible, bool):
        flexible = [flexible] * nf
    flexible = list(flexible)
    if flexible and all(isinstance(z, (int, float)) and not isinstance(z, bool) for z in flexible):
        wn = 2 * math.pi * modal_analysis(arm, [th[1]], joints="pinned", theta1=th[0]).frequencies_hz[0]
        if len(flexible) == nf:
            flexible = [(w, z) for w, z in zip(wn, flexible)]
    if len(flexible) != nf:
        raise InputError("flexible", flexible, f"must give (wn, zeta) for each of the {nf} flexible modes")
    for i, wz in enumerate(flexible):
        poles += pair(f"flexible[{i}]", wz)
    return np.array(poles)


def partial_placement(A, B, move, targets) -> np.ndarray:
    """Gain ``F Y`` moving the eigenvalues ``move`` of ``A`` to ``targets``, the others fixed.

    ``Y`` spans the real left invariant subspace of the moved eigenvalues (``Y A = M Y``), so
    ``A - B F Y`` keeps every other eigenvalue of ``A`` and gives the moved ones the
    eigenvalues of ``M - (Y B) F``, placed with :func:`control.place`.

    Parameters
    ----------
    A, B : ndarray
        State and input matrices (here the sampled loop already closed by a base gain).
    move : ndarray of bool
        Which eigenvalues of ``A`` (in :func:`scipy.linalg.eig` order) to move, closed under
        conjugation.
    targets : ndarray of complex
        Their new values, one per moved eigenvalue (conjugate pairs).

    Returns
    -------
    ndarray, shape (m, n)
        The additional gain.
    """
    import control as ct
    from scipy.linalg import eig

    lam, W = eig(A, left=True, right=False)
    rows = []
    for k in np.nonzero(move)[0]:
        if lam[k].imag < -1e-12:
            continue
        w = W[:, k].conj()
        rows += [w.real] if abs(lam[k].imag) <= 1e-12 else [w.real, w.imag]
    Y = np.array(rows)
    M = np.linalg.lstsq(Y.T, (Y @ A).T, rcond=None)[0].T
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Convergence was not reached")
        F = np.asarray(ct.place(M, Y @ B, np.asarray(targets)))
    return F @ Y


def _moved_targets(s, keep, speed, rate):
    """z-plane targets of the moved poles ``s`` (1/s): frequency x speed, damping >= 0.7."""
    out = []
    for v in s[keep]:
        wn = abs(v)
        if abs(v.imag) <= 1e-9:
            out.append(np.exp(v.real * speed / rate))
            continue
        z = max(-v.real / wn, MOVED_DAMPING)
        w2 = wn * speed
        p = complex(-z * w2, math.copysign(w2 * math.sqrt(max(1 - z * z, 0.0)), v.imag))
        out.append(np.exp(p / rate))
    return np.array(out)


def _rule_placement(arm, th, th_ref, rate, transition):
    """The default: partial placement on top of the tuned PD (see the module docstring)."""
    from scipy.linalg import eig

    from flexcontrol.design.pd import _admissible, design_pd, modal_rates
    from flexcontrol.design.margins import loop_margins
    from flexcontrol.linear.modal import modal_controllability

    pd = design_pd(arm, theta_ref=th_ref, theta=th, rate=rate, transition=None)
    lm = linearize_matrices(arm, th, dt=1.0 / rate)
    A0 = lm.A - lm.B @ pd.gain
    s = np.log(eig(A0, right=False).astype(complex)) * rate
    mc = modal_controllability(arm, th, rate=rate)
    move = np.ones(len(s), bool)
    for fl in mc.frequencies_hz[~mc.controllable]:
        move &= np.abs(np.abs(s) / (2 * math.pi) - fl) > 0.05 * fl
    move &= np.abs(s) < 2 * math.pi * MOVE_BANDWIDTH * rate
    from flexcontrol.design.lqr import design_lqr

    from flexcontrol.design.base import refined_model

    bound = GAIN_BOUND * float(np.max(np.abs(design_lqr(arm, theta_ref=th_ref, theta=th, rate=rate,
                                                           transition=None).gain)))
    refined = refined_model(arm, th, rate)
    for speed in SPEEDUPS:
        try:
            K = pd.gain + partial_placement(A0, lm.B, move, _moved_targets(s, move, speed, rate))
        except (ValueError, np.linalg.LinAlgError):
            continue
        if np.max(np.abs(K)) > bound or not _admissible(lm.A, lm.B, K, 1.0 / rate, refined):
            continue
        tr = resolve_transition(arm, th, transition, gain=K, rate=rate)
        d = _static_design("place", arm, th, th_ref, rate, K, discrete=True, info={}, transition=tr)
        m = loop_margins(arm, d, disk=False, peaks=False)
        if m.success and all(c.phase_margin_deg >= 30.0 for c in m.channels.values()):
            sig, zmin = modal_rates(d.sampled_poles, rate, mc.frequencies_hz[~mc.controllable])
            d.info.update(rule="partial", speedup=speed, moved_damping=MOVED_DAMPING, decay_rate_1_s=sig,
                          min_damping=zmin, left_alone_hz=mc.frequencies_hz[~mc.controllable].tolist(),
                          discrete=True, transition_s=None if tr is None else tr.total_time)
            return d
    raise InputError("arm", arm.parameters.name, f"no partial placement on the tuned PD meets the robustness rule (gain bound {bound:.3g})")


def design_place(arm: Arm, *, theta_ref=(0.0, 0.0), theta=None, poles=None, rigid=None, flexible=None,
                 discrete: bool = True, transition="auto", rate: float = DEFAULT_RATE) -> Design:
    """State feedback by pole placement: by rule (default) or at given poles.

    Parameters
    ----------
    arm : Arm
        The arm.
    theta_ref : (float, float)
        Joint set-point, rad.
    theta : (float, float), optional
        Design configuration, rad (default ``theta_ref``).
    poles : array_like, optional
        The 2 nq desired poles, 1/s (conjugate pairs; each pole at most twice, the number of
        inputs): full placement.
    rigid, flexible
        Full placement at :func:`placement_poles` (the missing one at its defaults there).
    discrete : bool
        Full placement on the ZOH model at ``rate`` (default) or on the continuous model.
    transition : "auto", SetpointTransition or None
        Set-point transition, as in :func:`~flexcontrol.design.lqr.design_lqr`.
    rate : float
        Controller rate, Hz.

    Returns
    -------
    Design
        ``info["rule"]`` is ``"partial"`` (with the speed-up and the left-alone modes) or
        ``"given"`` (with the poles).

    Raises
    ------
    InputError
        If the pole set cannot be placed (wrong count, unpaired complex poles, multiplicity
        above 2, or unstable poles), or no rule placement passes the robustness checks.

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> d = design_place(Arm.from_preset(), theta_ref=(0.0, 0.5), flexible=(0.2, 0.1, 0.05, 0.05))
    >>> z = np.exp(np.array(d.info["poles"]) / d.rate)
    >>> bool(np.allclose(np.sort_complex(d.poles), np.sort_complex(z), rtol=1e-6))
    True
    """
    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    if poles is None and rigid is None and flexible is None:
        return _rule_placement(arm, th, th_ref, rate, transition)
    p = _given_poles(arm, th, poles, rigid, flexible)
    K = _full_placement(arm, th, p, rate, discrete)
    tr = resolve_transition(arm, th, transition, gain=K, rate=rate)
    return _static_design("place", arm, th, th_ref, rate, K, discrete=discrete, transition=tr,
                          info={"rule": "given", "poles": p.tolist(), "discrete": discrete,
                                "transition_s": None if tr is None else tr.total_time})


def _given_poles(arm, th, poles, rigid, flexible):
    nx = 2 * arm.nq
    if poles is None:
        kw = {k: v for k, v in (("rigid", rigid), ("flexible", flexible)) if v is not None}
        return placement_poles(arm, th, **kw)
    try:
        p = np.asarray(poles, dtype=complex).ravel()
    except (TypeError, ValueError):
        raise InputError("poles", poles, f"must be {nx} numbers (1/s)") from None
    if p.shape != (nx,) or not np.all(np.isfinite(p)):
        raise InputError("poles", poles, f"must be {nx} finite poles (1/s)")
    if np.any(p.real >= 0):
        raise InputError("poles", p.tolist(), "must all have negative real part")
    cp = np.sort_complex(p[np.abs(p.imag) > 0])
    if not np.allclose(np.sort_complex(cp.conj()), cp):
        raise InputError("poles", p.tolist(), "must come in complex-conjugate pairs")
    for v in p:
        if np.sum(np.isclose(p, v, rtol=1e-9, atol=1e-12)) > 2:
            raise InputError("poles", complex(v), "is repeated more than twice (2 inputs)")
    return p


def _full_placement(arm, th, p, rate, discrete):
    import control as ct

    lm = linearize_matrices(arm, th, dt=1.0 / rate if discrete else None)
    target = np.exp(p / rate) if discrete else p
    try:
        with warnings.catch_warnings():
            # place_poles' robustness iteration may stop early; accuracy is checked below
            warnings.filterwarnings("ignore", message="Convergence was not reached")
            K = np.asarray(ct.place(lm.A, lm.B, target))
    except (ValueError, np.linalg.LinAlgError) as err:
        raise InputError("poles", np.round(p, 4).tolist(), f"cannot be placed ({str(err).splitlines()[0]})") from None
    got = np.sort_complex(np.linalg.eigvals(lm.A - lm.B @ K))
    if not np.allclose(got, np.sort_complex(target), rtol=1e-4, atol=1e-6):
        raise InputError("poles", np.round(p, 4).tolist(), "could not be placed accurately (ill-conditioned)")
    return K
