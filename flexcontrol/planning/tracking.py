"""Feedback around a plan, and plans evaluated on plants that are not their design model.

:func:`plan_lqr` designs a time-varying discrete LQR along the plan: the exact step Jacobians
``A_k, B_k`` of the design model along ``(x_ref[k], u_ff[k])`` (:mod:`flexcontrol.planning.shooting`)
and a backward Riccati recursion from the infinite-horizon solution at the final rest state. The
feedback acts on the error of the plan's full state (joint angles, deflections and rates), so on
the design model, where the plan is exact, it stays at the size of the integration error and
cannot worsen the open-loop tracking. The feedback torque integrates its own increments, which
are weighted (:data:`PLAN_LQR_RATE`), so its gain rolls off above the loop's bandwidth: a
static-gain LQR sampled at 1 kHz destabilises the benchmark arm's 4th modes (231 Hz), and a
short stiff arm's (626 Hz, above the Nyquist frequency) even with 243 times its input
weights. The gains are then checked on the exact model with two more modes per link
(frozen-time sampled closed loops along the plan) and made gentler if a mode still grows.

:class:`PlanTracker` follows the sampled-controller protocol of :func:`flexcontrol.simulate`
(attributes ``controller``, ``rate``, ``sensor``, ``arm``, ``feedforward``, ``torque_limit``), so
``simulate(plant, plan.q0, controller=tracker, duration=...)`` replays the plan with feedback on any
plant, the state mapped onto the design model's coordinates by the simulator.
:func:`evaluate_plan` does that for a list of plants and returns the tip errors.

Examples
--------
>>> import math
>>> from flexcontrol import Arm
>>> from flexcontrol.planning.paths import line
>>> from flexcontrol.planning.inversion import plan_inversion
>>> arm = Arm.from_preset()
>>> c = math.cos(math.pi / 4)
>>> plan = plan_inversion(arm, line((0.4 * c, 0.4 * c), (0.8 * c, 0.8 * c), 1.5))
>>> tr, err = track_plan(arm, plan, plan_lqr(arm, plan))
>>> tr.success, err["tip_rms_move"] < 1e-4
(True, True)
"""

from __future__ import annotations

import math

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.planning.plan import FeedforwardPlan

__all__ = ["PlanTracker", "ScheduledPlanTracker", "LQGPlanTracker", "PlanLoop", "FEEDBACKS", "plan_lqr", "feedback_gain", "track_plan", "tracking_errors", "evaluate_plan", "replay_plan",
           "design_model"]


#: Default weights of :func:`plan_lqr`, per second: state groups (joint angles 1/rad^2,
#: deflections 1/m^2, joint rates s^2/rad^2, deflection rates s^2/m^2), inputs 1/(N m)^2 and the
#: tip-position error 1/m^2. The tip error is what a plan is for; joints are weighted lightly and
#: deflections not at all (their feedback spills over into unmodelled modes), and the input
#: weights are ten times those of the regulator design so that the 1 kHz loop stays stable on a
#: plant with three modes per link; the spillover check of :func:`plan_lqr` raises them further
#: where a plant with two more modes per link needs it.
PLAN_LQR_Q = (10.0, 0.0, 0.1, 0.0)
PLAN_LQR_R = (10.0, 100.0)
PLAN_LQR_TIP = 1e4
#: Weight of the feedback torque's increments per sample, as a multiple of the input weights: the
#: feedback integrates its increments, so its gain rolls off above the loop's bandwidth and the
#: sampled loop leaves modes the design model does not have (and those above the Nyquist
#: frequency) alone. None: a static-gain LQR.
PLAN_LQR_RATE = 10.0
#: Spillover check of :func:`plan_lqr`: modes per link added to the design model's, and how many
#: threefold raises of the input weights it may make.
PLAN_LQR_EXTRA_MODES = 2
PLAN_LQR_MAX_RAISES = 5
#: Damping ratio the spillover check grants the check plant's highest mode (a growth rate below
#: ``zeta * omega_max`` is what any real structure's damping removes; 1e-3 is at the low end of
#: measured structural damping of metal beams).
PLAN_LQR_MIN_DAMPING = 1e-3


def _weights(arm, Q, R, dt):
    nq = arm.nq
    q = PLAN_LQR_Q if Q is None else Q
    if np.ndim(q) == 1 and len(q) == 4:
        q = np.concatenate([[q[0]] * 2, [q[1]] * (nq - 2), [q[2]] * 2, [q[3]] * (nq - 2)])
    Qm = np.diag(q) if np.ndim(q) == 1 else np.asarray(q, dtype=float)
    r = PLAN_LQR_R if R is None else R
    Rm = np.diag(r) if np.ndim(r) == 1 else np.asarray(r, dtype=float)
    if Qm.shape != (2 * nq, 2 * nq) or Rm.shape != (2, 2):
        raise InputError("Q", np.shape(Q), f"must give ({2 * nq}, {2 * nq}) state and (2, 2) input weights")
    return Qm * dt, Rm * dt


def _frozen_plant(arm, plan: FeedforwardPlan, plant):
    """``plant`` sampled at rest at the plan's configurations at five samples: ``[(k, Phi, Gamma)]``
    (zero-order hold at the plan's rate), the state map onto ``arm`` and the highest modal angular
    frequency (rad/s)."""
    from scipy.linalg import expm

    from flexcontrol.linear.system import linearize
    from flexcontrol.model.plant import state_map

    n, out, w_max = len(plan.t), [], 0.0
    for k in sorted({0, n // 4, n // 2, (3 * n) // 4, n - 1}):
        lin = linearize(plant, theta=tuple(float(v) for v in plan.x_ref[k, :2]))
        A, B = np.asarray(lin.A), np.asarray(lin.B)
        m = A.shape[0]
        E = expm(np.block([[A, B], [np.zeros((2, m + 2))]]) * plan.dt)
        out.append((k, E[:m, :m], E[:m, m:]))
        w_max = max(w_max, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return out, state_map(arm, plant), w_max


def _growth(frozen, S, K) -> float:
    """Largest ``ln(spectral radius) / dt`` of the frozen closed loops (see :func:`spillover_growth`)."""
    nx, growth = S.shape[0], -np.inf
    for k, Phi, Gam in frozen:
        Kx = K[k][:, :nx] @ S
        if K.shape[2] == nx:
            M = Phi - Gam @ Kx
        else:  # u_k = (I - Ku) u_(k-1) - Kx x_k: the feedback's own state u_(k-1)
            Iu = np.eye(2) - K[k][:, nx:]
            M = np.block([[Phi - Gam @ Kx, Gam @ Iu], [-Kx, Iu]])
        growth = max(growth, float(np.log(np.max(np.abs(np.linalg.eigvals(M))))))
    return growth


def spillover_growth(arm, plan: FeedforwardPlan, K, plant) -> tuple[float, float]:
    """Growth rate of the frozen-time sampled closed loop of ``plant`` under the gains ``K`` of a
    tracker of ``plan`` (``Phi - Gamma K_k S``, or with the feedback's own state for an input-rate
    gain): ``plant`` linearised at rest at the plan's configurations at five samples, zero-order
    hold at the plan's rate, ``S`` the state map onto ``arm``'s coordinates.

    Returns
    -------
    (float, float)
        ``ln(spectral radius) / dt`` (1/s; above 0 the loop is unstable) and the plant's highest
        modal angular frequency (rad/s).
    """
    frozen, S, w_max = _frozen_plant(arm, plan, plant)
    return _growth(frozen, S, K) / plan.dt, w_max


def plan_lqr(arm, plan: FeedforwardPlan, *, Q=None, R=None, tip_weight: float = PLAN_LQR_TIP,
             substeps: int | None = None, input_rate: float | None = PLAN_LQR_RATE,
             extra_modes: int | None = PLAN_LQR_EXTRA_MODES, return_info: bool = False, warn: bool = True):
    """Time-varying discrete LQR gains along ``plan`` on its design model ``arm``, checked against
    spillover into unmodelled modes.

    The gains are designed on ``arm``; then the frozen-time sampled closed loop is formed with the
    exact model of the same arm with ``extra_modes`` more modes per link
    (:func:`spillover_growth`). If a mode grows faster than structural damping of
    :data:`PLAN_LQR_MIN_DAMPING` at the plant's highest mode would remove (the check plant is
    undamped: the modes the feedback does not see stay on the unit circle to round-off), the input
    weights are raised threefold and the gains designed again, up to :data:`PLAN_LQR_MAX_RAISES`
    times. Along a rigid plan (no trajectory of the flexible model) no raise may pass: the
    :class:`~flexcontrol.errors.StabilityWarning` then says so.

    Parameters
    ----------
    arm : Arm
        The plan's design model.
    plan : FeedforwardPlan
    Q, R : array_like, optional
        State and input weights per second (4 group values or a full matrix; 2 values or a
        matrix), scaled by the plan's period; default :data:`PLAN_LQR_Q`, :data:`PLAN_LQR_R`.
    tip_weight : float
        Weight of the tip-position error (1/m^2 per second), added to ``Q`` through the tip
        Jacobian along the plan.
    substeps : int, optional
        RK4 steps per period of the linearisation (default the plan's own).
    input_rate : float or None
        Weight of the per-sample increments of the feedback torque, as a multiple of ``R``
        (default :data:`PLAN_LQR_RATE`); None designs a static-gain LQR on the state alone.
    extra_modes : int or None
        Modes per link added for the spillover check (None: no check).
    return_info : bool
        Also return ``{"input_weight_scale", "spillover_growth" (1/s), "check_plant",
        "check_passed"}``.
    warn : bool
        Warn (:class:`~flexcontrol.errors.StabilityWarning`) when no raise passes the check; with
        ``False`` the failure is only in ``info["check_passed"]`` (for callers that report it).

    Returns
    -------
    ndarray, shape (n, 2, 2 nq + 2) (or (n, 2, 2 nq) with ``input_rate=None``)
        Gain ``K_k`` at each plan sample (the last one holds after the plan) on
        ``(x - x_ref[k], du_(k-1))``: the feedback torque is ``du_k = du_(k-1) - K_k (...)``
        (:class:`PlanTracker`); with ``return_info``, ``(K, info)``. A check that no raise
        passes is reported in ``info`` and with a warning.
    """
    from flexcontrol.model.plant import MAX_MODES, plant_from_spec

    Qd, Rd = _weights(arm, Q, R, plan.dt)
    lin = _linearisation(arm, plan, Qd, tip_weight, substeps)
    K = _riccati(*lin, Rd, input_rate, plan)
    info = {"input_weight_scale": 1.0, "spillover_growth": None, "check_plant": None, "check_passed": None}
    modes = max(m.n for m in arm.modes)
    n_check = None if extra_modes is None else min(MAX_MODES, modes + int(extra_modes))
    if n_check is None or n_check <= modes:
        return (K, info) if return_info else K
    spec = f"exact:{n_check}"
    frozen, S, w_max = _frozen_plant(arm, plan, plant_from_spec(arm, spec))
    limit = PLAN_LQR_MIN_DAMPING * w_max * plan.dt  # per sample
    growth, scale = _growth(frozen, S, K), 1.0
    for _ in range(PLAN_LQR_MAX_RAISES):
        if growth <= limit:
            break
        scale *= 3.0
        K = _riccati(*lin, Rd * scale, input_rate, plan)
        growth = _growth(frozen, S, K)
    info.update(input_weight_scale=scale, spillover_growth=growth / plan.dt, check_plant=spec,
                check_passed=bool(growth <= limit))
    if growth > limit and warn:
        import warnings

        from flexcontrol.errors import StabilityWarning

        warnings.warn(f"plan_lqr: the feedback destabilises the {spec} plant (growth rate {growth / plan.dt:.4g} 1/s) "
                      f"even with {scale:g} times the input weights", StabilityWarning, stacklevel=2)
    return (K, info) if return_info else K


def _linearisation(arm, plan, Qd, tip_weight, substeps):
    """Step Jacobians ``A_k``, ``B_k`` of the design model along the plan and the state weights
    ``Q_k`` with the tip error (per sample)."""
    from flexcontrol.planning.shooting import discrete_model

    nx = 2 * arm.nq
    if plan.x_ref.shape[1] != nx:
        raise InputError("plan", plan.x_ref.shape[1], f"has a state size different from the arm's ({nx})")
    ss = int(substeps or plan.info.get("substeps", 2))
    dm = discrete_model(arm, plan.dt, ss)
    X, U = np.asarray(plan.x_ref), np.asarray(plan.u_ff)
    _, S = dm.rollout(X, U[:, None, :])
    A, B = dm.jacobians(S[:, 0], U)
    Jt = dm.tip(X[:, :arm.nq])[1]
    Ct = np.concatenate([Jt, np.zeros_like(Jt)], axis=2)  # tip error from the state error
    return A, B, Qd + tip_weight * plan.dt * np.einsum("kai,kaj->kij", Ct, Ct)


def _riccati(A, B, Qk, Rd, input_rate, plan):
    """The backward Riccati recursion of :func:`plan_lqr` (weights per sample); with ``input_rate``
    on the state ``(dx, du_(k-1))`` with input the increment ``du_k - du_(k-1)`` (weighted
    ``input_rate * Rd``; ``du_(k-1)`` weighted ``Rd``)."""
    from scipy.linalg import solve_discrete_are

    n, nx = A.shape[0], A.shape[1]
    if input_rate is not None:
        Aa = np.zeros((n, nx + 2, nx + 2))
        Aa[:, :nx, :nx], Aa[:, :nx, nx:], Aa[:, nx:, nx:] = A, B, np.eye(2)
        Ba = np.concatenate([B, np.broadcast_to(np.eye(2), (n, 2, 2))], axis=1)
        Qa = np.zeros((n, nx + 2, nx + 2))
        Qa[:, :nx, :nx], Qa[:, nx:, nx:] = Qk, Rd
        A, B, Qk, Rd, nx = Aa, Ba, Qa, float(input_rate) * Rd, nx + 2
    P = solve_discrete_are(A[-1], B[-1], Qk[-1], Rd)
    K = np.empty((n, 2, nx))
    K[-1] = np.linalg.solve(Rd + B[-1].T @ P @ B[-1], B[-1].T @ P @ A[-1])
    for k in range(n - 2, -1, -1):
        Ak, Bk = A[k], B[k]
        BP = Bk.T @ P
        K[k] = np.linalg.solve(Rd + BP @ Bk, BP @ Ak)
        P = Qk[k] + Ak.T @ P @ (Ak - Bk @ K[k])
        P = 0.5 * (P + P.T)
    if not np.all(np.isfinite(K)):
        raise InputError("plan", plan.method, "gives a non-finite LQR gain along it (the plan left the model's validity)")
    return K


class PlanTracker:
    """Feedforward plus state feedback around a plan: ``u = u_ff(t) - K_k (x - x_ref[k])``, or with
    an input-rate gain (:func:`plan_lqr`'s default) ``u = u_ff(t) + du_k``,
    ``du_k = du_(k-1) - K_k (x - x_ref[k], du_(k-1))``.

    Follows the sampled-controller protocol (see the module docstring).

    Parameters
    ----------
    plan : FeedforwardPlan
    gain : array_like, shape (2, 2 nq) or (n, 2, 2 nq), optional
        A fixed gain or one per plan sample; the last is held after the plan. Default: the
        time-varying LQR designed along the plan on ``arm`` by :func:`plan_lqr` (with ``options``).
    arm : Arm, optional
        The plan's design model (the simulator maps a different plant's state onto it).
    torque_limit : (2,), optional
        Saturation, N m.
    **options
        Options of :func:`plan_lqr` (with ``gain`` None).
    """

    sensor = None

    def __init__(self, plan: FeedforwardPlan, gain=None, *, arm=None, torque_limit=None, **options):
        if gain is None:       # the time-varying LQR along the plan on ``arm`` (plan_lqr, with ``options``)
            if arm is None:
                raise InputError("arm", None, "is needed to design the gain along the plan")
            gain = plan_lqr(arm, plan, **options)
        K = np.array(gain, dtype=float)
        nx = plan.x_ref.shape[1]
        n = len(plan.t)
        if K.shape == (2, nx):
            K = np.broadcast_to(K, (n, 2, nx))
        if K.shape not in ((n, 2, nx), (n, 2, nx + 2)) or not np.all(np.isfinite(K)):
            raise InputError("gain", K.shape, f"must be a finite (2, {nx}), ({n}, 2, {nx}) or ({n}, 2, {nx + 2}) gain")
        self.plan, self.gain, self.arm, self.torque_limit = plan, K, arm, torque_limit
        self._nx, self._du = nx, np.zeros(2)
        self.rate = plan.rate
        self._u = np.vstack([plan.u_ff[:-1], plan.holding_torque[None] if plan.method != "joint-pd" else plan.u_ff[-1:]])

    def _index(self, t: float) -> int:
        return min(max(int(round(float(t) * self.rate)), 0), len(self.plan.t) - 1)

    def controller(self, t: float, y) -> np.ndarray:
        """The feedback part at sample time ``t`` for the design-model state ``y``, N m. With a
        gain on the feedback's previous torque (:func:`plan_lqr`'s default) the tracker has a
        state: call it once per sample, after :meth:`reset`."""
        k = self._index(t)
        dx = np.asarray(y, dtype=float) - self.plan.x_ref[k]
        if self.gain.shape[2] == self._nx:
            return -self.gain[k] @ dx
        self._du = self._du - self.gain[k] @ np.concatenate([dx, self._du])
        return self._du.copy()

    def feedforward(self, t):
        """The plan's held torque at time(s) ``t``, N m (after the plan its ``holding_torque``)."""
        t = np.asarray(t, dtype=float)
        k = np.clip(np.round(t * self.rate).astype(int), 0, len(self.plan.t) - 1)
        u = self._u[k]
        return u

    def __call__(self, t: float, x) -> np.ndarray:
        """Feedforward plus feedback at sample time ``t`` for the state ``x``, N m (a plain
        controller ``u = f(t, x)``: the simulator then feeds it the plant's own state)."""
        return self.feedforward(t) + self.controller(t, x)

    def loop(self) -> "PlanLoop":
        """The sampled-controller protocol view of this tracker (not callable, so the simulator maps
        a plant that differs from :attr:`arm` onto its coordinates and adds :meth:`feedforward`)."""
        return PlanLoop(self)

    def reset(self) -> None:
        """Forget the feedback's previous torque (before a run)."""
        self._du = np.zeros(2)


class _Feedback:
    """The tracker's feedback as the simulator's controller (callable, with ``reset``)."""

    def __init__(self, tracker):
        self._tracker = tracker

    def __call__(self, t, y):
        return self._tracker.controller(t, y)

    def reset(self) -> None:
        self._tracker.reset()


class PlanLoop:
    """Sampled-controller protocol object of a :class:`PlanTracker`: attributes ``controller`` (the
    feedback), ``feedforward``, ``rate``, ``sensor`` (None: full state), ``arm`` (design model) and
    ``torque_limit``."""

    def __init__(self, tracker: PlanTracker):
        self.tracker = tracker
        self.controller, self.feedforward = _Feedback(tracker), tracker.feedforward
        self.rate, self.sensor, self.arm, self.torque_limit = tracker.rate, None, tracker.arm, tracker.torque_limit

    def reset(self) -> None:
        """Forget the tracker's state."""
        self.tracker.reset()


#: Feedback designs around a plan, by name (see :func:`feedback_gain`).
FEEDBACKS = ("tvlqr", "lqr", "pd")


def feedback_gain(arm, plan: FeedforwardPlan, controller: str = "lqr") -> np.ndarray:
    """A tracking gain for ``plan``: ``"tvlqr"`` the time-varying LQR designed along it
    (:func:`plan_lqr`: tracks the full state, robust default for replays), ``"lqr"`` the discrete
    LQR and ``"pd"`` the joint PD designed at the rigid configuration in the middle of the move,
    at the plan's rate.

    Returns
    -------
    ndarray, shape (n, 2, 2 nq) or (2, 2 nq)
    """
    from flexcontrol.design import design_lqr, design_pd

    if controller == "tvlqr":
        return plan_lqr(arm, plan)
    k = int(np.argmin(np.abs(plan.t - (plan.t_pre + 0.5 * plan.move_duration))))
    theta = tuple(float(v) for v in plan.x_ref[k, :2])
    if controller == "lqr":
        return np.asarray(design_lqr(arm, theta_ref=theta, discrete=True, rate=plan.rate).gain)
    if controller == "pd":
        return np.asarray(design_pd(arm, theta_ref=theta, rate=plan.rate).gain)
    raise InputError("controller", controller, f"must be one of {', '.join(FEEDBACKS)}")


def track_plan(arm, plan: FeedforwardPlan, gain, *, settle: float = 0.5, plant=None, **simulate_options):
    """Simulate ``plan`` with feedback ``u = u_ff - K (x - x_ref)`` at the plan's rate, from the plan's
    initial coordinates at rest, for the plan plus ``settle`` s.

    Parameters
    ----------
    arm : Arm
        The plan's design model.
    plan : FeedforwardPlan
    gain : array_like
        See :class:`PlanTracker`.
    settle : float
        Simulated time after the plan, s.
    plant : Arm, optional
        The simulated arm (default ``arm``); its state is mapped onto ``arm``'s coordinates.
    simulate_options
        Passed to :func:`flexcontrol.simulate`.

    Returns
    -------
    (Trajectory, dict)
        The trajectory and :func:`tracking_errors` (empty if the run stopped before the move ended:
        ``Trajectory.status`` says why).
    """
    from flexcontrol.sim.simulator import simulate

    if isinstance(settle, bool) or not isinstance(settle, (int, float)) or not math.isfinite(settle) or settle < 0:
        raise InputError("settle", settle, "must be a time >= 0 in s")
    plant = arm if plant is None else plant
    q0 = np.zeros(plant.nq)
    q0[:2] = plan.q0[:2]
    if plant.nq == arm.nq:
        q0 = plan.q0
    elif plant.parameters.gravity != (0.0, 0.0):
        q0 = plant.equilibrium(plan.q0[:2])[0][:plant.nq]   # at rest under gravity: the plant's own sag
    n = int(round((plan.duration + settle) * plan.rate))
    loop = PlanTracker(plan, gain, arm=arm).loop()
    tr = simulate(plant, q0, duration=n / plan.rate, controller=loop, **simulate_options)
    if not tr.success and (len(tr.t) == 0 or tr.t[-1] < plan.t_pre + plan.move_duration):
        return tr, {}
    return tr, tracking_errors(plan, tr)


def tracking_errors(plan: FeedforwardPlan, traj) -> dict:
    """Tip errors of a simulated trajectory against the plan's desired path.

    Returns
    -------
    dict
        ``tip_rms_move`` (RMS tip error during the move, m), ``tip_max_move`` (m),
        ``residual_vibration`` (largest tip error after the move, m), ``tip_max_before`` (largest
        tip error before the move starts, m), ``final_tip_error`` (m, at the end of the run).
    """
    t = np.asarray(traj.t) - plan.t_pre
    T = plan.move_duration
    ref = np.stack([np.interp(t + plan.t_pre, plan.t, plan.tip_ref[:, i]) for i in range(2)], axis=1)
    err = np.linalg.norm(np.asarray(traj.tip) - ref, axis=1)
    move = (t >= 0) & (t <= T)
    after, before = t > T, t < 0
    if not np.any(move):
        raise InputError("traj", len(t), "does not cover the move")
    return {"tip_rms_move": float(np.sqrt(np.mean(err[move] ** 2))), "tip_max_move": float(np.max(err[move])),
            "residual_vibration": float(np.max(err[after])) if np.any(after) else 0.0,
            "tip_max_before": float(np.max(err[before])) if np.any(before) else 0.0,
            "final_tip_error": float(np.linalg.norm(np.asarray(traj.tip)[-1] - plan.tip_ref[-1]))}


def evaluate_plan(arm, plan: FeedforwardPlan, plants: dict, *, gain=None, settle: float = 0.5,
                  baseline: FeedforwardPlan | None = None) -> dict:
    """Replay ``plan`` (and optionally a ``baseline`` plan, e.g. rigid computed torque) with the same
    feedback on each plant of ``plants`` (``{name: Arm}``).

    Parameters
    ----------
    arm : Arm
        The plan's design model (the feedback is designed on it).
    plan : FeedforwardPlan
    plants : dict
        Plants by name: e.g. the exact model, payload +-0.1 kg, EI +-10 %.
    gain : array_like, optional
        A fixed (2, 2 nq) feedback gain for both plans; default the same design rule for each, a
        time-varying LQR along it (:func:`plan_lqr`).
    settle : float
        Simulated time after the plan, s.
    baseline : FeedforwardPlan, optional
        Another plan of the same move (e.g. :func:`~flexcontrol.planning.baselines.computed_torque_plan`).

    Returns
    -------
    dict
        ``{name: {"plan": {..., "status"}, "baseline": {...}}}`` with :func:`tracking_errors`,
        the trajectory status of every run (a failed run reports its status, not errors) and
        ``feedback_check``: the spillover check of each time-varying LQR (:func:`plan_lqr`'s
        info; e.g. the LQR along a rigid plan that no raise of its weights keeps stable).
    """
    checks = {}

    def design(p):
        K, checks[id(p)] = plan_lqr(arm, p, return_info=True, warn=False)
        return K

    K = design(plan) if gain is None else gain
    Kb = None
    if baseline is not None:
        Kb = design(baseline) if gain is None or np.ndim(gain) == 3 else gain
    out = {}
    for name, plant in plants.items():
        row = {}
        for key, p, g in (("plan", plan, K), ("baseline", baseline, Kb)):
            if p is None:
                continue
            tr, err = track_plan(arm, p, g, settle=settle, plant=plant)
            row[key] = {"status": tr.status, "success": tr.success, "message": tr.message,
                        "feedback_check": checks.get(id(p)), **(err if tr.success else {})}
        out[name] = row
    return out


def design_model(arm, plan: FeedforwardPlan):
    """The arm a plan was computed on: ``arm``'s parameters with the model kind recorded in the plan
    (``plan.info["model"]``, default ``arm``'s own)."""
    kind = plan.info.get("model", getattr(arm, "model", "explicit"))
    if kind != getattr(arm, "model", "explicit"):
        from flexcontrol.model.arm import Arm

        arm = Arm(arm.parameters, model=kind)
    if plan.x_ref.shape[1] != 2 * arm.nq:
        raise InputError("plan", f"{plan.x_ref.shape[1]} states",
                         f"does not fit the {kind} model of these parameters ({2 * arm.nq} states)")
    return arm


def replay_plan(arm, plan: FeedforwardPlan, *, plant=None, feedback: str = "tvlqr", settle: float = 0.5,
                **simulate_options):
    """Replay ``plan`` with feedback on ``plant``: the library call behind ``simulate --plan``.

    Parameters
    ----------
    arm : Arm
        Parameters of the plan's arm (the design model kind is taken from the plan).
    plan : FeedforwardPlan
    plant : Arm, optional
        The simulated arm (default the design model).
    feedback : {"tvlqr", "lqr", "pd", "none"}
        Feedback around the plan (see :func:`feedback_gain`; ``"none"``: open loop). For a plan,
        ``"lqr"`` is read as the LQR designed along it (``"tvlqr"``); ``"lqr-mid"`` is the
        discrete LQR at the middle of the move.
    settle : float
        Simulated time after the plan, s.

    Returns
    -------
    (Trajectory, dict)
        The trajectory and :func:`tracking_errors` (plus ``design_model``).
    """
    design = design_model(arm, plan)
    kind = {"lqr": "tvlqr", "lqr-mid": "lqr"}.get(feedback, feedback)
    gain = np.zeros((2, 2 * design.nq)) if kind == "none" else feedback_gain(design, plan, kind)
    tr, err = track_plan(design, plan, gain, settle=settle, plant=plant, **simulate_options)
    return tr, dict(err, design_model=str(getattr(design, "model", "explicit")))


class ScheduledPlanTracker:
    """``u = u_ff(t) - K(theta2) (x - x_ref(t))`` with the gain of a scheduled controller.

    ``scheduled`` is a :class:`flexcontrol.design.ScheduledFeedback` (its ``gain_at`` gives the
    gain interpolated in the measured elbow angle); ``plan`` a :class:`FeedforwardPlan`.
    """

    def __init__(self, plan, scheduled):
        self.plan, self.scheduled = plan, scheduled

    def reset(self) -> None:
        """Stateless."""

    def __call__(self, t: float, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return self.plan.feedforward(t)[0] - self.scheduled.gain_at(float(x[1])) @ (x - self.plan.reference(t)[0])


class LQGPlanTracker:
    """The Kalman filter and regulator of an LQG design around a time-varying reference.

    ``xhat = xpred + M (y - y_lin - C xpred)``, ``u = u_ff(t) - K (xhat - (x_ref(t) - x_lin))``,
    ``xpred = Ad xhat + Bd (u - u_lin)`` with the matrices of ``lqg`` (a :class:`flexcontrol.design.LQGController`,
    linearised at rest: ``u_lin`` its holding torques under gravity, else zero). On the
    first call after :meth:`reset` the joint-angle estimates start from the encoder readings.
    """

    def __init__(self, plan, lqg):
        self.plan = plan
        self.K, self.M, self.Ad, self.Bd, self.C = lqg.K, lqg.M, lqg.Ad, lqg.Bd, lqg.C
        self.x_lin, self.y_lin = np.asarray(lqg.x_lin, dtype=float), np.asarray(lqg.y_lin, dtype=float)
        self.u_lin, self._xpred = None if getattr(lqg, "u_ff", None) is None else np.asarray(lqg.u_lin, dtype=float), None

    def reset(self) -> None:
        """Forget the estimate."""
        self._xpred = None

    def __call__(self, t: float, y) -> np.ndarray:
        dy = np.asarray(y, dtype=float) - self.y_lin
        if self._xpred is None:
            self._xpred = np.zeros(len(self.x_lin))
            self._xpred[:2] = dy[:2]
        xhat = self._xpred + self.M @ (dy - self.C @ self._xpred)
        u = self.plan.feedforward(t)[0] - self.K @ (xhat - (self.plan.reference(t)[0] - self.x_lin))
        self._xpred = self.Ad @ xhat + self.Bd @ (u if self.u_lin is None else u - self.u_lin)
        return u
