"""Parts of :meth:`~flexcontrol.mpc.problem.MPCProblem.create`: the reference arrays and the
terminal weight (discrete Riccati solution of the sampled linearisation)."""

from __future__ import annotations

import math

import numpy as np

from flexcontrol.errors import InputError


def _reference(arm, target, x_ref, u_ref, lim):
    """Reference states (M, 2 nq) and torques (M, 2) from a target or explicit arrays.

    A target's reference is its rest state (the deflected equilibrium under gravity) and, unless
    ``u_ref`` is given, the torques that hold it there (zero without gravity)."""
    from flexcontrol.linear.system import check_arm, check_configuration

    nx = 2 * arm.nq
    gravity = arm.parameters.gravity != (0.0, 0.0)
    if x_ref is not None and target is not None:
        raise InputError("target", target, "must not be given together with x_ref")
    hold = None
    if x_ref is None:
        x0, hold = check_arm(arm).equilibrium(check_configuration(arm, (0.0, 0.0) if target is None else target))
        X = x0[None, :]
        if lim is not None and u_ref is None and np.any(np.abs(hold) > np.asarray(lim)):
            raise InputError("target", [float(v) for v in X[0, :2]], f"needs holding torques {np.round(hold, 6).tolist()} "
                             f"N m under gravity, beyond the torque limit {list(lim)} N m")
    elif gravity and u_ref is None:
        raise InputError("u_ref", None, "must be given with x_ref on an arm under gravity (the torques along the "
                         "reference, N m; a target's are its holding torques)")
    else:
        try:
            X = np.atleast_2d(np.array(x_ref, dtype=float))
        except (TypeError, ValueError):
            raise InputError("x_ref", x_ref, f"must be an (M, {nx}) array") from None
        if X.ndim != 2 or X.shape[1] != nx or not np.all(np.isfinite(X)):
            raise InputError("x_ref", X.shape, f"must be a finite (M, {nx}) array")
    M = X.shape[0]
    if u_ref is None:
        return X, (np.zeros((M, 2)) if not gravity else np.repeat(np.asarray(hold, dtype=float)[None], M, axis=0))
    try:
        Ur = np.atleast_2d(np.array(u_ref, dtype=float))
    except (TypeError, ValueError):
        raise InputError("u_ref", u_ref, "must be an (M, 2) array in N m") from None
    if Ur.shape == (1, 2):
        Ur = np.repeat(Ur, M, axis=0)
    if Ur.shape != (M, 2) or not np.all(np.isfinite(Ur)):
        raise InputError("u_ref", Ur.shape, f"must be a finite ({M}, 2) array in N m")
    if lim is not None and np.any(np.abs(Ur) > np.asarray(lim) + 1e-12):
        k = int(np.argmax(np.max(np.abs(Ur) / np.asarray(lim), axis=1)))
        raise InputError(f"u_ref[{k}]", Ur[k].tolist(), f"exceeds the torque limit {list(lim)} N m")
    return X, Ur


def _terminal_weight(arm, x, u, rate, output, weights, tau):
    """Discrete (discounted) LQR (P, K) at (x, u) for the stage cost, sampled at ``rate``."""
    import scipy.linalg as sla

    from flexcontrol.linear.system import linearize_matrices

    dt = 1.0 / rate
    lm = linearize_matrices(arm, x=x, u=u, dt=dt, outputs=(output,))
    nx = 2 * arm.nq
    Cz = np.vstack([lm.C, np.eye(nx)[2:]])
    from flexcontrol.mpc.weights import _stage_weight

    W = _stage_weight(weights)
    Q = Cz.T @ W @ Cz * dt + 1e-9 * np.eye(nx)
    R = weights.torque * dt
    g = 1.0 if tau is None else math.exp(-dt / tau)
    Ad, Bd = math.sqrt(g) * lm.A, math.sqrt(g) * lm.B
    try:
        P = sla.solve_discrete_are(Ad, Bd, Q, R)
    except (ValueError, np.linalg.LinAlgError) as err:
        raise InputError("weights", "stage weights", f"give no stabilising Riccati solution ({err})") from None
    P = 0.5 * (P + P.T)
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    if not np.all(np.isfinite(P)) or np.max(np.abs(np.linalg.eigvals(lm.A - lm.B @ K))) >= 1.0:
        raise InputError("weights", "stage weights", "give no stabilising Riccati solution")
    return P, K


def _default_weights(arm, X, rate, output, weights):
    """``weights``, or for ``output="joints"`` the default DLQR's weights at ``rate`` at the joint
    angles in the middle of the reference ``X``."""
    if weights is not None or output != "joints":
        return weights
    from flexcontrol.mpc.defaults import lqr_defaults

    theta = tuple(float(v) for v in X[X.shape[0] // 2, :2])
    return lqr_defaults(arm, target=theta, rate=rate, transition=None)[0]


def _check_transition(transition, explicit_reference: bool) -> None:
    if transition is None:
        return
    from flexcontrol.design.setpoint import SetpointTransition

    if not isinstance(transition, SetpointTransition):
        raise InputError("transition", type(transition).__name__, "must be a SetpointTransition or None")
    if explicit_reference:
        raise InputError("transition", "given", "applies to a target only (not with x_ref or u_ref)")
