"""Collocated joint PD.

Examples
--------
>>> from flexcontrol import Arm
>>> from flexcontrol.design.pd import design_pd
>>> design_pd(Arm.from_preset(), theta_ref=(0.5, 0.5)).stable
True
"""

from __future__ import annotations

import numpy as np

from flexcontrol.design.base import DEFAULT_RATE, Design, _gain_pair, _setup, _static_design
from flexcontrol.errors import InputError
from flexcontrol.model.arm import Arm

__all__ = ["design_pd"]


def design_pd(arm: Arm, *, kp=(2.0, 1.0), kd=(0.3, 0.05), theta_ref=(0.0, 0.0), theta=None,
              rate: float = DEFAULT_RATE) -> Design:
    """Collocated joint PD: ``tau_i = kp_i (theta_ref_i - theta_i) - kd_i theta_i_dot``.

    Parameters
    ----------
    arm : Arm
        The arm.
    kp : float or (float, float)
        Proportional gains, N m/rad.
    kd : float or (float, float)
        Rate gains, N m s/rad. Keep them moderate: the elbow loop sees a very small effective
        inertia, and a large ``kd[1]`` makes the 1 kHz sampled loop unstable
        (check :attr:`Design.stable`).
    theta_ref : (float, float)
        Joint set-point, rad.
    theta : (float, float), optional
        Configuration of the closed-loop linear model, rad (default ``theta_ref``).
    rate : float
        Controller rate, Hz.

    Returns
    -------
    Design

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> d = design_pd(Arm.from_preset(), theta_ref=(0.2, 0.0))
    >>> float(d.gain[0, 0]), float(d.gain[0, 6]), d.stable
    (2.0, 0.3, True)
    """
    th, th_ref, rate = _setup(arm, theta, theta_ref, rate)
    kp = _gain_pair("kp", kp)
    kd = _gain_pair("kd", kd)
    if np.any(kp <= 0):
        raise InputError("kp", kp.tolist(), "must be > 0 N m/rad (a rigid mode stays unstable otherwise)")
    nq = arm.nq
    K = np.zeros((2, 2 * nq))
    K[0, 0], K[1, 1] = kp
    K[0, nq], K[1, nq + 1] = kd
    return _static_design("pd", arm, th, th_ref, rate, K, discrete=False,
                          info={"kp": kp.tolist(), "kd": kd.tolist()})
