"""One string registry of the toolbox's closed-loop controllers, for scripts, studies and the CLI.

``build(name, arm, target=...)`` designs the controller ``name`` on the design model ``arm`` and
returns a :class:`Controller` (a :class:`~flexcontrol.sim.protocols.SampledController`): the
sampled controller, its rate, its sensor model and its design model, the attributes :func:`flexcontrol.simulate` takes from it (so ``simulate(plant, q0,
controller=build("lqr", arm, target=(0.5, 0.5)))`` runs it on a plant that is not its design
model). Each entry says which options apply to it: an option that does not apply is an error,
never silently ignored.

=========== ==================================================== ===================
name        controller                                           options
=========== ==================================================== ===================
pd          collocated joint PD (encoders only)                  rate
place       discrete pole placement                              rate
lqr         LQR (continuous design, sampled)                     rate
dlqr        discrete LQR at the sample rate                      rate
lqg         LQG from encoders and root strain gauges             rate
shaped      input shaping (ZV/ZVD/EI) feedforward on LQR or PD   rate
redefined-  reflected-tip (redefined output) feedback,           rate
output      minimum phase by construction
composite   two-time-scale composite controller                  rate
lmpc        linear MPC on OSQP                                   rate, horizon
nmpc        nonlinear MPC, IPOPT to convergence                  rate, horizon
nmpc-rti    nonlinear MPC, real-time iteration                   rate, horizon
=========== ==================================================== ===================

Every controller's torque is saturated at ``torque_limit`` (N m) by the simulator; the MPCs also
carry it as a constraint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from collections.abc import Callable
from typing import Any

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.model.arm import Arm
from flexcontrol.sim.protocols import ControlLaw, Sensor

__all__ = ["CONTROLLERS", "Controller", "build", "options_for"]


@dataclass(frozen=True)
class _Entry:
    description: str
    options: tuple[str, ...]
    factory: Callable


@dataclass(frozen=True, eq=False)
class Controller:
    """A built controller, in the form :func:`flexcontrol.simulate` accepts.

    Attributes
    ----------
    name : str
        Registry name.
    controller : callable
        ``u = controller(t, y)`` (N m), sampled at ``rate`` and held.
    rate : float
        Sample rate, Hz.
    sensor : callable or None
        ``y = sensor(t, x)``; None for full-state feedback.
    arm : Arm
        The design model.
    torque_limit : tuple of float or None
        Saturation ``(|u1|, |u2|)``, N m.
    design : object
        What the design function returned (a ``Design``, an MPC object ...).
    info : dict
        Labelled design facts (horizon, weights ...).
    """

    name: str
    controller: ControlLaw
    rate: float
    sensor: Sensor | None
    arm: Arm
    torque_limit: tuple[float, float] | None
    design: Any
    info: dict = field(default_factory=dict)

    def statistics(self) -> dict | None:
        """Per-step solver statistics of an MPC (median and p99 step time, fallbacks), else None."""
        stats = getattr(self.design, "statistics", None)
        return stats().summary() if callable(stats) else None


def _design(fn_name: str, **fixed):
    def factory(arm, *, target, rate, torque_limit, horizon, options):
        from flexcontrol import design

        fn = getattr(design, fn_name)
        kw = dict(fixed, theta_ref=tuple(target), **options)
        if rate is not None:
            kw["rate"] = rate
        return fn(arm, **kw), {}
    return factory


def _mpc(kind: str):
    def factory(arm, *, target, rate, torque_limit, horizon, options):
        from flexcontrol import mpc

        kw = dict(options, target=tuple(target), torque_limit=torque_limit)
        if horizon is not None:
            kw["horizon"] = horizon
        if rate is not None:
            kw["rate"] = rate
        ctrl = mpc.build(kind, arm, **kw)
        return ctrl, {"horizon": ctrl.problem.horizon, "rate_hz": ctrl.rate}
    return factory


#: name -> entry (description, applicable options, factory).
CONTROLLERS: dict[str, _Entry] = {
    "pd": _Entry("collocated joint PD", ("rate",), _design("design_pd")),
    "place": _Entry("discrete pole placement", ("rate",), _design("design_place")),
    "lqr": _Entry("LQR", ("rate",), _design("design_lqr")),
    "dlqr": _Entry("discrete LQR", ("rate",), _design("design_lqr", discrete=True)),
    "lqg": _Entry("LQG (encoders and strain gauges)", ("rate",), _design("design_lqg")),
    "shaped": _Entry("input shaping (ZVD) on LQR", ("rate",), _design("design_shaped")),
    "redefined-output": _Entry("reflected-tip (redefined output) feedback", ("rate",), _design("design_redefined_output")),
    "composite": _Entry("two-time-scale composite (Siciliano & Book)", ("rate",), _design("design_composite")),
    "lmpc": _Entry("linear MPC (OSQP)", ("rate", "horizon"), _mpc("lmpc")),
    "nmpc": _Entry("nonlinear MPC (IPOPT)", ("rate", "horizon"), _mpc("nmpc")),
    "nmpc-rti": _Entry("nonlinear MPC (real-time iteration)", ("rate", "horizon"), _mpc("nmpc-rti")),
}


#: Longest MPC horizon (samples); longer ones are refused before anything is built.
MAX_HORIZON = 2000
#: Longest sample period of a controller, s: no control loop of an arm samples more slowly.
MAX_PERIOD_S = 1000.0


def _check_rate(arm, rate: float) -> None:
    """A rate whose period exceeds :data:`MAX_PERIOD_S` is refused; one below twice the design
    model's highest natural frequency gets a warning (the sampled loop aliases those modes)."""
    import warnings

    from flexcontrol.errors import FlexcontrolWarning

    if 1.0 / rate > MAX_PERIOD_S:
        raise InputError("rate", rate, f"must give a sample period of at most {MAX_PERIOD_S:g} s (its period is {1.0 / rate:.3g} s)")
    f = float(arm.highest_frequency_hz)
    if rate < 2.0 * f:
        warnings.warn(f"rate {rate:g} Hz is below twice the design model's highest natural frequency ({f:.4g} Hz): "
                      "the sampled loop aliases its modes", FlexcontrolWarning, stacklevel=3)
#: Longest horizon of the nonlinear MPCs: their NLP (IPOPT) or condensed QP (RTI) is built symbolically,
#: and the build time grows quickly with the horizon (minutes beyond this).
MAX_NLP_HORIZON = 400


def _check_horizon(name: str, arm, horizon) -> None:
    """Range and memory of an MPC horizon, before the MPC is built."""
    from flexcontrol.checks import integer
    from flexcontrol.limits import check_bytes

    high = MAX_NLP_HORIZON if name in ("nmpc", "nmpc-rti") else MAX_HORIZON
    n = integer("horizon", horizon, low=1, high=high)
    nx, nu = 2 * arm.nq, 2
    # the condensed QP: Hessian (N nu)^2 and the state prediction matrix (N nx) x (N nu), float64
    check_bytes(8.0 * ((n * nu) ** 2 + n * nx * n * nu), what="horizon", detail=f"a horizon of {n} samples", value=n)


def options_for(name: str) -> tuple[str, ...]:
    """The options (besides target and torque limit) that apply to controller ``name``."""
    return _entry(name).options


def _entry(name: str) -> _Entry:
    if name not in CONTROLLERS:
        raise InputError("controller", name, f"is not a controller (known: {', '.join(CONTROLLERS)})")
    return CONTROLLERS[name]


def _check_limit(torque_limit):
    if torque_limit is None:
        return None
    try:
        lim = tuple(float(v) for v in torque_limit)
    except (TypeError, ValueError):
        raise InputError("torque_limit", torque_limit, "must be two torques in N m") from None
    if len(lim) != 2 or not all(math.isfinite(v) and v > 0 for v in lim):
        raise InputError("torque_limit", list(torque_limit), "must be two finite torques > 0 in N m")
    return lim


def build(name: str, arm, *, target, rate: float | None = None, horizon: int | None = None,
          torque_limit=None, **options) -> Controller:
    """Design controller ``name`` on the design model ``arm`` for the joint set-point ``target``.

    Parameters
    ----------
    name : str
        A key of :data:`CONTROLLERS`.
    arm : Arm
        Design model.
    target : (float, float)
        Joint set-point, rad.
    rate : float, optional
        Sample rate, Hz (default: the design's own, 1 kHz for linear designs, 100 Hz for MPC).
    horizon : int, optional
        MPC horizon, samples (MPC only).
    torque_limit : (float, float), optional
        Torque saturation, N m (every controller; MPCs also as a constraint).
    **options
        Further keyword options of the design function (``flexcontrol.design.design_NAME``) or of
        :func:`flexcontrol.mpc.build` (e.g. ``modal_deflection=None`` for an MPC without the
        deflection constraint); an unknown one is an error.

    Returns
    -------
    Controller

    Raises
    ------
    InputError
        Unknown name, or an option that does not apply to this controller.

    Examples
    --------
    >>> from flexcontrol import Arm
    >>> c = build("lqr", Arm.from_preset(), target=(0.5, 0.5), torque_limit=(0.3, 0.15))
    >>> c.rate, c.torque_limit
    (1000.0, (0.3, 0.15))
    >>> build("lqr", Arm.from_preset(), target=(0.5, 0.5), horizon=10)
    Traceback (most recent call last):
    ...
    flexcontrol.errors.InputError: horizon does not apply to controller 'lqr' (its options: rate) (got 10)
    """
    entry = _entry(name)
    for opt, val in (("rate", rate), ("horizon", horizon)):
        if val is not None and opt not in entry.options:
            raise InputError(opt, val, f"does not apply to controller {name!r} (its options: {', '.join(entry.options)})")
    tgt = np.asarray(target, dtype=float).reshape(-1)
    if tgt.shape != (2,) or not np.all(np.isfinite(tgt)):
        raise InputError("target", target, "must be two finite joint angles in rad")
    if rate is not None and (not math.isfinite(rate) or rate <= 0):
        raise InputError("rate", rate, "must be a rate > 0 in Hz")
    if rate is not None:
        _check_rate(arm, float(rate))
    lim = _check_limit(torque_limit)
    if horizon is not None:
        _check_horizon(name, arm, horizon)
    try:
        obj, info = entry.factory(arm, target=tgt, rate=rate, torque_limit=lim, horizon=horizon, options=options)
    except TypeError as err:
        if "unexpected keyword" not in str(err):
            raise
        raise InputError("options", sorted(options), f"do not apply to controller {name!r} ({err})") from None
    ctrl = getattr(obj, "controller", obj)
    out_rate = float(info.get("rate_hz", getattr(obj, "rate", rate or 1000.0)))
    return Controller(name=name, controller=ctrl, rate=out_rate, sensor=getattr(obj, "sensor", None),
                      arm=arm, torque_limit=lim, design=obj, info=dict(info))
