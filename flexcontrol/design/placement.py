"""Pole placement on the sampled model.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.design.placement import design_place
>>> design_place(Arm.from_preset(), theta_ref=(0.5, 0.5)).stable
True
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from flexcontrol.design.base import DEFAULT_RATE, Design, _setup, _static_design
from flexcontrol.errors import InputError
from flexcontrol.linear.modal import modal_analysis
from flexcontrol.linear.system import check_arm, check_configuration, linearize_matrices
from flexcontrol.model.arm import Arm

__all__ = ["placement_poles", "design_place"]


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


def design_place(arm: Arm, *, theta_ref=(0.0, 0.0), theta=None, poles=None,
                 rigid=((2.0, 0.7), (3.0, 0.7)), flexible=(0.2, 0.1, 0.02, 0.02), discrete: bool = True,
                 rate: float = DEFAULT_RATE) -> Design:
    """State feedback placing the closed-loop poles (:func:`control.place`).

    With ``discrete=True`` (default) the poles ``p`` (given in the s-plane) are placed at
    ``z = exp(p / rate)`` on the ZOH model, so the sampled loop has exactly the poles asked for;
    a continuous placement of the lightly damped high modes needs rate gains that a 1 kHz loop
    cannot realise.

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
        inputs). Default: :func:`placement_poles` from ``rigid`` and ``flexible``.
    rigid, flexible
        See :func:`placement_poles`.
    discrete : bool
        Place on the ZOH model at ``rate`` (default) or on the continuous model.
    rate : float
        Controller rate, Hz.

    Returns
    -------
    Design

    Raises
    ------
    InputError
        If the pole set cannot be placed (wrong count, unpaired complex poles, multiplicity
        above 2, or unstable poles).

    Examples
    --------
    >>> import numpy as np
    >>> from flexcontrol import Arm
    >>> d = design_place(Arm.from_preset(), theta_ref=(0.0, 0.5))
    >>> z = np.exp(np.array(d.info["poles"]) / d.rate)
    >>> bool(np.allclose(np.sort_complex(d.poles), np.sort_complex(z), rtol=1e-6)), d.stable
    (True, True)
    """
    import control as ct

    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    nx = 2 * arm.nq
    if poles is None:
        p = placement_poles(arm, th, rigid=rigid, flexible=flexible)
    else:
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
    return _static_design("place", arm, th, th_ref, rate, K, discrete=discrete,
                          info={"poles": p.tolist(), "discrete": discrete})
