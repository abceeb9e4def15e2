"""The sampled-data run of the finite-element arm: one Exudyn solve per controller sample.

The system is built fresh for each run (:func:`flexcontrol.model.fem_build.build_system`) and
integrated by Exudyn's implicit generalized-alpha solver, initialised once; per sample the held
torque is written to the loads and the solver continues to the next sample time
(``SolveSteps``) at a fixed step, so the state persists between samples without a restart. A
Newton iteration that fails halves the step (Exudyn's step reduction) down to the plant's
minimum step; below it the run ends with status ``"fem-step-failed"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flexcontrol.errors import InputError
from flexcontrol.model.fem_build import build_system
from flexcontrol.model.fem_field import Projector, strain_energy

__all__ = ["FEMRun", "run"]


@dataclass(frozen=True, eq=False)
class FEMRun:
    """What a run of the finite-element arm produced (arrays per sample, up to the stop).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times, s.
    x : ndarray, shape (n, 2 nq)
        The state in the view's coordinates (joint angles, modal deflections; rad, m, rates).
    u : ndarray, shape (n, 2)
        Applied torques, N m (``u[k]`` from ``t[k]``; the last row repeats).
    tip : ndarray, shape (n, 2)
        End-effector position (link 2's last node), m.
    energy : ndarray, shape (n,)
        Kinetic plus elastic energy of the finite-element arm, J.
    status, message : str
        ``"success"`` or the reason of the stop, and a one-line account with the time.
    t_fail : float or None
        Time of the stop, s.
    stats : dict
        ``nsteps`` (solver steps), ``nfev`` (Newton iterations), ``njac`` (Jacobians), ``step``
        (the step, s).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    tip: np.ndarray
    energy: np.ndarray
    status: str
    message: str
    t_fail: float | None
    stats: dict


class _Stop(Exception):
    def __init__(self, status: str, message: str, t: float):
        super().__init__(message)
        self.status, self.message, self.t = status, message, t


class _Solver:
    """Exudyn's generalized-alpha solver on a built system, advanced sample by sample."""

    def __init__(self, plant, x0: np.ndarray, t_end: float, step: float):
        import exudyn as exu

        self.sys = sys = build_system(plant)
        lay, mbs = sys.layout, sys.mbs
        initial = exu.ConfigurationType.Initial
        mbs.systemData.SetODE2Coordinates(x0[:lay.size].tolist(), configuration=initial)
        mbs.systemData.SetODE2Coordinates_t(x0[lay.size:].tolist(), configuration=initial)
        ti = sys.settings.timeIntegration
        ti.startTime, ti.endTime = 0.0, float(t_end)
        ti.numberOfSteps = max(1, math.ceil(t_end / step - 1e-9))
        ti.minimumStepSize = plant.minimum_step(step)
        self.solver = exu.MainSolverImplicitSecondOrder()
        if not self.solver.InitializeSolver(mbs, sys.settings):
            raise _Stop("fem-step-failed", "the solver could not initialise (initial accelerations) at t = 0 s", 0.0)
        self.solver.ComputeMassMatrix(mbs)
        self.mass = np.array(self.solver.GetSystemMassMatrix())[:lay.size, :lay.size]
        self.step, self.min_step = step, plant.minimum_step(step)
        self.nsteps = 0
        self.held = None
        self.initial, self.current = initial, exu.ConfigurationType.Current

    def state(self) -> np.ndarray:
        data = self.sys.mbs.systemData
        return np.concatenate([data.GetODE2Coordinates(), data.GetODE2Coordinates_t()])

    def torque(self, u: np.ndarray, t: float) -> None:
        """Hold the torque ``u`` from time ``t``; when it changes, restart the integrator there."""
        if self.held is not None and np.array_equal(u, self.held):
            return
        mbs, (on_hub1, on_hub2, on_tip1) = self.sys.mbs, self.sys.loads
        mbs.SetLoadParameter(on_hub1, "loadVector", [0.0, 0.0, float(u[0])])
        mbs.SetLoadParameter(on_hub2, "loadVector", [0.0, 0.0, float(u[1])])
        mbs.SetLoadParameter(on_tip1, "loadVector", [0.0, 0.0, -float(u[1])])
        self._restart(mbs.systemData.GetSystemState(), t)
        self.held = np.array(u, dtype=float)

    def _restart(self, system_state, t: float) -> None:
        """Continue from ``system_state`` at time ``t`` with accelerations consistent with the
        loads. Generalized-alpha carries algorithmic accelerations from step to step; across a
        torque jump they would mix the old and the new load, an error proportional to the step
        at every jump (at t = 0 too: the solver was initialised without torque)."""
        mbs = self.sys.mbs
        mbs.systemData.SetSystemState(systemStateList=system_state, configuration=self.current)
        mbs.systemData.SetSystemState(systemStateList=system_state, configuration=self.initial)
        self.sys.settings.timeIntegration.startTime = t
        self.solver.InitializeSolverInitialConditions(mbs, self.sys.settings)

    def advance(self, t0: float, t1: float) -> None:
        """Integrate from ``t0`` to ``t1`` at the largest step <= the plant's that divides it. A
        step that lands on a clamp's wrong branch is retried from ``t0`` at a quarter of the
        step, down to the minimum step."""
        start = self.sys.mbs.systemData.GetSystemState()
        step = self.step
        while True:
            m = max(1, math.ceil((t1 - t0) / step - 1e-9))
            h = (t1 - t0) / m
            self._solve(t1, h)
            flipped = _flipped_clamp(self.sys.layout, self.state())
            if flipped is None:
                self.nsteps += m
                return
            if step / 4 < self.min_step * (1 - 1e-9):
                raise _Stop("fem-step-failed", f"the implicit step failed at t = {t0:.6g} s: the clamp of {flipped} "
                                               f"converged half a turn off at every step down to {h:.3g} s", t0)
            step /= 4
            self._restart(start, t0)

    def _solve(self, t1: float, h: float) -> None:
        it = self.solver.it
        it.endTime, it.currentStepSize, it.maxStepSize = t1, h, h
        try:
            ok = self.solver.SolveSteps(self.sys.mbs, self.sys.settings)
        except Exception as err:  # Exudyn raises on a singular system or a diverged Newton iteration
            raise _Stop("fem-step-failed", _failed(it.currentTime, h, f"{type(err).__name__}: {err}"),
                        float(it.currentTime)) from None
        if not ok or it.currentTime < t1 - 1e-9 * max(1.0, t1):
            raise _Stop("fem-step-failed", _failed(it.currentTime, h, self.solver.GetErrorString()),
                        float(it.currentTime))

    def stats(self) -> dict:
        it = self.solver.it
        return dict(nsteps=int(self.nsteps), nfev=int(it.newtonStepsCount), njac=int(it.newtonJacobiCount))


def _failed(t: float, h: float, why: str) -> str:
    why = " ".join(str(why).split()) or "no convergence"
    why = why if len(why) <= 160 else why[:157] + "..."
    return (f"the implicit step failed at t = {t:.6g} s: Newton's method did not converge at step {h:.3g} s "
            f"nor at the reduced steps down to the minimum ({why})")


@dataclass
class _Record:
    """Per-sample outputs, filled up to the stop."""

    x: np.ndarray
    u: np.ndarray
    tip: np.ndarray
    energy: np.ndarray
    n: int = 0


def run(plant, grid: np.ndarray, x0: np.ndarray, *, uff=None, controller=None, sensor=None, umax=None,
        design=None, joint_limits: bool = False, max_deflection: float = math.inf, progress=None) -> FEMRun:
    """Run ``plant`` on the sample grid ``grid`` from the FEM state ``x0``.

    Parameters
    ----------
    plant : FEMPlant
    grid : ndarray, shape (n,)
        Sample times, s (the torque is held between them).
    x0 : ndarray, shape (2 plant.layout.size,)
        Initial ODE2 coordinates and rates.
    uff : ndarray, shape (n - 1, 2), optional
        Open-loop torque per interval, N m (added to the controller's).
    controller, sensor : callable, optional
        ``u = controller(t, y)`` with ``y = sensor(t, x)`` (default ``y = x``), ``x`` the state in
        the coordinates of ``design`` (an :class:`~flexcontrol.model.arm.Arm`; default the view).
    umax : ndarray, shape (2,), optional
        Saturation of the total torque, N m.
    joint_limits : bool
        Stop with ``"joint-limit"`` outside the parameters' joint ranges.
    max_deflection : float
        Declared range: each link's tip deflection over its length; beyond it ``"model-invalid"``.
    progress : callable, optional
        Called with the fraction done.

    Returns
    -------
    FEMRun
    """
    n = len(grid)
    step = plant.time_step(float(np.median(np.diff(grid))) if n > 1 else float(grid[-1]))
    view = Projector(plant.layout, plant.view.modes)
    seen = view if design is None or design is plant.view else Projector(plant.layout, design.modes)
    rec = _Record(np.zeros((n, 2 * view.nq)), np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n))
    status, message, t_fail, solver = "success", f"reached t = {grid[-1]:.6g} s", None, None
    try:
        solver = _Solver(plant, x0, grid[-1], step)
        _loop(plant, solver, grid, rec, view, seen, uff, controller, sensor, umax, joint_limits, max_deflection,
              progress)
    except _Stop as stop:
        status, message, t_fail = stop.status, stop.message, stop.t
        if status == "fem-step-failed" and rec.n > 0:  # what the arm was doing: a diverging loop or not
            k = rec.n - 1
            message += (f"; at t = {grid[k]:.6g} s the torque was ({rec.u[k, 0]:.4g}, {rec.u[k, 1]:.4g}) N m, "
                        f"the largest so far {np.max(np.abs(rec.u[:k + 1])):.4g} N m")
    k = max(rec.n, 1)
    stats = dict(solver.stats() if solver is not None else dict(nsteps=0, nfev=0, njac=0), step=step)
    return FEMRun(t=grid[:k].copy(), x=rec.x[:k], u=rec.u[:k], tip=rec.tip[:k], energy=rec.energy[:k],
                  status=status, message=message, t_fail=t_fail, stats=stats)


def _loop(plant, solver, grid, rec, view, seen, uff, controller, sensor, umax, joint_limits, max_deflection,
          progress):
    n = len(grid) - 1
    every = max(1, n // 200)
    u = np.zeros(2)
    for k in range(n + 1):
        t = float(grid[k])
        state = solver.state()
        _record(plant, solver, rec, k, state, view, joint_limits, max_deflection, t)
        if k == n:
            break
        uc = np.zeros(2)
        if controller is not None:
            try:
                y = seen(state)
                if sensor is not None:
                    y = sensor(t, y)
                answer = controller(t, y)
            except Exception as err:  # the run ends here; the samples so far are kept
                text = " ".join(str(err).split()) or "no message"
                text = text if len(text) <= 200 else text[:197] + "..."
                rec.u[k] = u
                raise _Stop("controller-error", f"the controller raised {type(err).__name__} at t = {t:.6g} s: "
                                                f"{text}", t) from None
            uc = _two_torques(answer)
        u = uc + (0.0 if uff is None else uff[k])
        if umax is not None:
            u = np.clip(u, -umax, umax)
        if not np.all(np.isfinite(u)):
            rec.u[k] = rec.u[k - 1] if k else 0.0
            raise _Stop("controller-error", f"torque became non-finite at t = {t:.6g} s", t)
        rec.u[k] = rec.u[k + 1] = u
        solver.torque(u, t)
        solver.advance(t, float(grid[k + 1]))
        if progress is not None and k % every == 0:
            progress((k + 1) / n)
    if progress is not None:
        progress(1.0)


def _two_torques(answer) -> np.ndarray:
    """The controller's answer as two torques; anything else is an interface error."""
    try:
        arr = np.asarray(answer, dtype=float)
    except (TypeError, ValueError):
        raise InputError("controller", type(answer).__name__, "must return two torques") from None
    if arr.shape != (2,):
        raise InputError("controller", arr.shape, "must return two torques")
    return arr


def _record(plant, solver, rec, k, state, view, joint_limits, max_deflection, t):
    """Store sample ``k`` and check it: finite, within the declared deflection range and (if
    asked) the joint ranges. A failed check stops the run with this sample as its last."""
    if not np.all(np.isfinite(state)):
        raise _Stop("diverged", f"state became non-finite at t = {t:.6g} s", t)
    lay = plant.layout
    x = view(state)
    rec.x[k] = x
    pos = state[:lay.size] + lay.reference
    rec.tip[k] = pos[lay.tip(2):lay.tip(2) + 2]
    vel = state[lay.size:]
    rec.energy[k] = 0.5 * vel @ solver.mass @ vel + strain_energy(lay, state[:lay.size], plant.elastic_stiffness)
    rec.n = k + 1
    w = np.abs(view.tip_deflections(state))
    lim = max_deflection * np.array(lay.lengths)
    if np.any(w > lim):
        raise _Stop("model-invalid", f"tip deflection left the declared range at t = {t:.6g} s: tip deflections "
                                     f"{w[0] * 1e3:.4g} mm (link 1), {w[1] * 1e3:.4g} mm (link 2) against "
                                     f"{lim[0] * 1e3:.4g} / {lim[1] * 1e3:.4g} mm (finite-element arm)", t)
    if joint_limits:
        lim1, lim2 = plant.parameters.limits.theta1, plant.parameters.limits.theta2
        th = x[:2]
        if not (lim1[0] <= th[0] <= lim1[1] and lim2[0] <= th[1] <= lim2[1]):
            raise _Stop("joint-limit", f"a joint angle left its declared range at t = {t:.6g} s: theta = "
                                       f"({th[0]:.4g}, {th[1]:.4g}) rad, ranges theta1 {list(lim1)}, theta2 "
                                       f"[{lim2[0]:.4g}, {lim2[1]:.4g}] rad", t)



def _flipped_clamp(lay, state: np.ndarray) -> str | None:
    """The clamp (hub 1 - link 1, hub 2 - link 2, link 2 - payload) whose body and cable tangent
    point apart, if any: the constraint tying a body's angle to a tangent also holds half a
    turn off, and a Newton iteration in a violent step may land there."""
    pos = state[:lay.size] + lay.reference
    for name, body, node in (("hub 1 and link 1's root", lay.hub1, lay.cable(1)),
                             ("hub 2 and link 2's root", lay.hub2, lay.cable(2)),
                             ("link 2's tip and the payload", lay.payload, lay.tip(2))):
        ang = pos[body + 2]
        if math.cos(ang) * pos[node + 2] + math.sin(ang) * pos[node + 3] <= 0.0:
            return name
    return None
