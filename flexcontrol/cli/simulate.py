"""``flexcontrol simulate``: one command for every simulation of the nonlinear arm.

* open loop under a torque PROFILE (``--torque``);
* closed loop under any controller of :mod:`flexcontrol.controllers` (``--controller NAME
  --target A B``), designed on the arm of ``--params``/``--preset`` and run on ``--plant``
  (default ``exact:3``: the untruncated model with three modes per link, a plant that is not the
  design model);
* a plan from ``flexcontrol plan`` as feedforward plus feedback (``--plan FILE``).

One set of options; an option that does not apply to the chosen mode or controller is an error
(exit 2), never ignored. ``--torque-limit`` saturates every controller. The arm's declared joint
ranges are enforced: a run that leaves them ends with status ``joint-limit`` (exit 1), keeping
everything up to that point.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Tuple

import numpy as np
import typer

from flexcontrol.cli.common import (JsonOpt, ParamsOpt, PresetOpt, distinct_files, fail, floats, heartbeat, info,
                                    input_file, joint_target, load_arm, nonblank, output_file, pair, print_rows,
                                    to_json)

__all__ = ["register", "DEFAULT_PLANT"]

#: The plant every controller is evaluated on unless ``--plant`` says otherwise.
DEFAULT_PLANT = "exact:3"
#: Lower bound of every controller's default rate, Hz (linear designs 1 kHz, MPCs 100 Hz).
MIN_DEFAULT_RATE = 10.0
#: Largest ``--horizon`` passed on (a C int; the MPC's own memory budget applies below it).
MAX_HORIZON = 2 ** 31 - 1


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate_cmd)


def _check_paths(out: Optional[Path], plot: Optional[Path]) -> None:
    """Check output paths before any computation: suffix and an existing, writable folder."""
    output_file("--out", out, (".npz", ".csv"))
    output_file("--plot", plot, (".png", ".pdf", ".svg"))
    if out is not None and plot is not None and out.resolve() == plot.resolve():
        fail(f"--out and --plot must be different files (got {str(out)!r} twice)")


def _check_inputs(out, plot, *, params, plan, plant_spec, torque) -> None:
    """Check the input files before any computation: each a regular file (a named pipe or a
    device is refused, not read), none of them an output file; and the form of ``--plant``."""
    input_file("--plan", plan)
    csv = _torque_files(torque)
    for path in csv:
        input_file("--torque csv", Path(path))
    if plant_spec is not None:
        kind, colon, n = plant_spec.partition(":")
        if colon and not n.strip():
            fail(f"--plant must give a count after the colon, e.g. '{kind.strip() or 'exact'}:3' (got {plant_spec!r})")
    plant_file = plant_spec if plant_spec is not None and plant_spec.endswith(".toml") else None
    inputs = [("--params", params), ("--plan", plan), ("--plant", plant_file), *(("--torque csv", p) for p in csv)]
    distinct_files([("--out", out), ("--plot", plot)], inputs)


def _torque_files(torque: Optional[str]) -> list[str]:
    """The files of the ``csv:FILE`` terms of a torque PROFILE."""
    if not torque:
        return []
    terms = (t.strip().partition(":") for t in torque.split("+"))
    return [path.strip() for kind, _, path in terms if kind.strip().lower() == "csv"]


def _check_rate(duration, rate, dt, *, closed_loop: bool) -> None:
    """Sizes checked before any design: a rate that does not divide the duration into whole
    samples, or a grid beyond the memory budget (:mod:`flexcontrol.limits`), is an error."""
    from flexcontrol.limits import check_samples

    for opt, v in (("--rate", rate), ("--dt", dt)):
        if v is not None and (not math.isfinite(v) or v <= 0):
            fail(f"{opt} must be a finite number > 0 (got {v})")
    if duration is None:
        return
    if closed_loop and rate is None:
        # the design's rate is known once it is designed; every default rate is >= 10 Hz, so that
        # bound refuses a grid far beyond the budget before the design (simulate checks the rest)
        check_samples(duration * MIN_DEFAULT_RATE + 1, nx=8,
                      cause=f" (duration {duration:g} s at {MIN_DEFAULT_RATE:g} Hz or more)")
        return
    if rate is not None:
        n = duration * rate
        if round(n) < 1 or abs(round(n) - n) > 1e-6 * max(1.0, n):
            fail(f"--duration must be a whole number of controller samples at --rate {rate:g} Hz (got {duration:g} s, "
                 f"{n:.6g} samples)")
    # the plant's state size is not known yet: the smallest (2 joints + 2 modes) gives the lower bound
    if rate is not None:
        check_samples(duration * rate + 1, nx=8, cause=f" (duration {duration:g} s at {rate:g} Hz)")
    else:
        step = 1e-3 if dt is None else dt
        check_samples(duration / step + 1, nx=8, cause=f" (duration {duration:g} s, output step {step:g} s)")


def _refuse(mode: str, **given) -> None:
    """Fail on the first option in ``given`` that was set (not None / not False)."""
    for opt, val in given.items():
        if val is not None and val is not False:
            fail(f"--{opt.replace('_', '-')} does not apply to {mode} (got {val!r})")


def _plant(arm, spec: Optional[str], default: Optional[str]):
    spec = spec if spec is not None else default
    if spec is None:
        return arm
    from flexcontrol.model import plant_from_spec

    return plant_from_spec(arm, spec)


def _start_state(plant, q0: Optional[str]) -> np.ndarray:
    q = np.zeros(plant.nq)
    if q0 is not None:
        vals = floats(q0, (2, plant.nq), "--q0")
        q[:len(vals)] = vals
    return q


def simulate_cmd(
    preset: Optional[str] = PresetOpt,
    params: Optional[Path] = ParamsOpt,
    plant_spec: Optional[str] = typer.Option(
        None, "--plant", help="Simulated plant: explicit|exact[:MODES], fem:N (the finite-element arm, "
                              "N cable elements per link) or a TOML file (default: the arm itself open loop, "
                              f"{DEFAULT_PLANT} closed loop)."),
    q0: Optional[str] = typer.Option(None, "--q0", help="Initial coordinates 'th1 th2 [d11 d12 d21 d22]' (rad, m)."),
    qd0: Optional[str] = typer.Option(None, "--qd0", help="Initial rates (rad/s, m/s); open loop."),
    torque: Optional[str] = typer.Option(None, "--torque", help="Open-loop torque PROFILE, e.g. 'pulse:0.2,0,0.5'."),
    duration: Optional[float] = typer.Option(None, "--duration", help="Simulated time, s (with --plan: default plan + 0.5 s)."),
    dt: Optional[float] = typer.Option(None, "--dt", help="Output step, s, open loop (default 1e-3)."),
    method: str = typer.Option("dop853", "--method", help="Integrator: dop853, rk4 or bdf."),
    rtol: float = typer.Option(1e-8, "--rtol", help="Relative tolerance of the integrator."),
    controller: Optional[str] = typer.Option(
        None, "--controller", help="pd, place, lqr, dlqr, lqg, shaped, redefined-output, composite, lmpc, nmpc or "
                                   "nmpc-rti; with --plan: lqr, pd or none."),
    target: Optional[Tuple[float, float]] = typer.Option(None, "--target", help="Joint set-point theta1 theta2, rad."),
    torque_limit: Optional[Tuple[float, float]] = typer.Option(None, "--torque-limit", help="Saturation |u1| |u2|, N m."),
    rate: Optional[float] = typer.Option(None, "--rate", help="Controller rate, Hz (default: 1 kHz designs, 100 Hz MPC)."),
    horizon: Optional[int] = typer.Option(None, "--horizon", help="MPC horizon, samples (MPC only)."),
    plan: Optional[Path] = typer.Option(None, "--plan", help="Plan file from 'flexcontrol plan' (feedforward + feedback)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Trajectory file (.npz or .csv)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Plot of the run (.png, .pdf or .svg)."),
    json_: bool = JsonOpt,
):
    """Simulate the nonlinear arm: open loop (--torque), closed loop (--controller, --target) or a plan (--plan).

    PROFILE terms (N m, s), joined with '+': zero | const:U1,U2 | step:U1,U2,T0 |
    pulse:U1,U2,T[,T0] (bang-bang +U for T then -U for T) | csv:FILE (rows t,u1,u2, held).
    """
    nonblank(preset=preset, plant=plant_spec, q0=q0, qd0=qd0, torque=torque, method=method, controller=controller)
    _check_paths(out, plot)
    _check_inputs(out, plot, params=params, plan=plan, plant_spec=plant_spec, torque=torque)
    if duration is not None and (not math.isfinite(duration) or duration <= 0):
        fail(f"--duration must be a finite number > 0 in s (got {duration})")
    _check_rate(duration, rate, dt, closed_loop=controller is not None or plan is not None)
    lim = None if torque_limit is None else pair(torque_limit, "--torque-limit", positive=True)
    arm = load_arm(preset, params)
    with heartbeat("simulate"):
        if plan is not None:
            _refuse("--plan", target=target, horizon=horizon, rate=rate, torque=torque, qd0=qd0, dt=dt, q0=q0)
            plant = _plant(arm, plant_spec, DEFAULT_PLANT)
            tr, summary = _run_plan(arm, plant, plan, controller or "lqr", duration, lim)
        elif controller is not None:
            _refuse(f"--controller {controller}", torque=torque, qd0=qd0, dt=dt)
            if duration is None or target is None:
                fail("--duration and --target are required with --controller")
            goal = joint_target(arm, target)
            plant = _plant(arm, plant_spec, DEFAULT_PLANT)
            tr, summary = _run_controller(arm, plant, controller, goal, _start_state(plant, q0),
                                          duration=duration, rate=rate, horizon=horizon, limit=lim, method=method,
                                          rtol=rtol)
        else:
            _refuse("open loop (no --controller)", target=target, horizon=horizon, rate=rate)
            if duration is None:
                fail("--duration is required")
            plant = _plant(arm, plant_spec, None)
            tr, summary = _run_open_loop(plant, q0, qd0, torque, duration=duration, dt=dt, method=method, rtol=rtol,
                                         limit=lim)
    _finish(plant, tr, summary, out=out, plot=plot, json_=json_)


def _run_open_loop(plant, q0, qd0, torque, *, duration, dt, method, rtol, limit):
    from flexcontrol.sim.profiles import TorqueProfile
    from flexcontrol.sim.simulator import simulate

    q = _start_state(plant, q0)
    qd = floats(qd0, plant.nq, "--qd0") if qd0 is not None else None
    if torque is not None and not torque.strip():
        fail(f"--torque must be a torque profile such as 'zero' or 'const:0.1,0' (got {torque!r})")
    prof = TorqueProfile.parse(torque) if torque else None
    tr = simulate(plant, q, qd, duration=duration, torque=prof, dt=dt, method=method, rtol=rtol,
                  torque_limit=limit if limit is not None else None, joint_limits=True)
    return tr, {"mode": "open loop", "plant": _describe(plant)}


def _run_controller(arm, plant, name, target, q_start, *, duration, rate, horizon, limit, method, rtol):
    from flexcontrol.controllers import build
    from flexcontrol.design.metrics import Manoeuvre, manoeuvre_metrics
    from flexcontrol.sim.simulator import simulate

    if horizon is not None and not 1 <= horizon <= MAX_HORIZON:
        fail(f"--horizon must be a number of samples between 1 and {MAX_HORIZON} (got {horizon})")
    ctrl = build(name, arm, target=target, rate=rate, horizon=horizon, torque_limit=limit)
    info(f"{name} on {_describe(plant)} (designed on {_describe(arm)}), {ctrl.rate:g} Hz, {duration:g} s ...")
    tr = simulate(plant, q_start, duration=duration, controller=ctrl, method=method, rtol=rtol, joint_limits=True)
    man = Manoeuvre(start=tuple(q_start[:2]), target=target, duration=duration, window=min(1.0, duration / 2))
    summary = {"mode": "closed loop", "controller": name, "plant": _describe(plant), "design_model": _describe(arm),
               "rate_hz": ctrl.rate, "torque_limit": None if limit is None else list(limit), **ctrl.info,
               "metrics": manoeuvre_metrics(_coordinates(plant), tr, man)}
    stats = ctrl.statistics()
    if stats is not None:
        summary["solver"] = stats
    return tr, summary


def _run_plan(arm, plant, path: Path, feedback: str, duration, limit):
    from flexcontrol import planning

    if feedback not in ("lqr", "pd", "none"):
        fail(f"--controller with --plan must be 'lqr' or 'pd' (or 'none': open loop) (got {feedback!r})")
    fp = _load_plan(planning, path)
    if fp.x_ref.shape[1] != 2 * arm.nq:
        fail(f"--plan {str(path)!r} has {fp.x_ref.shape[1]} states; the design model has {2 * arm.nq}")
    settle = 0.5 if duration is None else duration - fp.duration
    if settle < 0:
        fail(f"--duration must cover the plan ({fp.duration:.4g} s) (got {duration})")
    opts = {} if limit is None else {"torque_limit": limit}
    tr, err = planning.replay_plan(arm, fp, plant=plant, feedback=feedback, settle=settle, **opts)
    design = err.pop("design_model", None)
    return tr, {"mode": "plan", "plan": str(path), "feedback": feedback, "plant": _describe(plant),
                "design_model": design or _describe(arm), "tracking": {f"{k}_m": v for k, v in err.items()}}


def _load_plan(planning, path: Path):
    """The plan file, with the defects the plan loader does not name as one-line errors (an empty
    or truncated archive would otherwise surface as an EOFError, which the command-line layer
    reads as end of input, i.e. an interruption)."""
    import zipfile

    if path.stat().st_size == 0:
        fail(f"--plan file {str(path)!r} is empty (got 0 bytes)")
    try:
        return planning.FeedforwardPlan.load(path)
    except (EOFError, zipfile.BadZipFile, IndexError, KeyError) as err:
        fail(f"--plan file {str(path)!r} is not a complete plan file (got {type(err).__name__}: "
             f"{' '.join(str(err).split())[:80]})")


def _describe(arm) -> str:
    kind = getattr(arm, "model", "explicit")
    if kind == "fem":  # the finite-element arm: its trajectories are in its view's coordinates
        return (f"{arm.spec}, {arm.elements} cable elements per link (q in the exact model's "
                f"{'+'.join(str(m.n) for m in arm.modes)} modes)")
    return f"{kind}, {'+'.join(str(m.n) for m in arm.modes)} modes"


def _coordinates(plant):
    """The Arm whose coordinates a trajectory of ``plant`` is in: the plant, or a finite-element
    plant's view (the exact model its deflection fields are projected onto)."""
    return getattr(plant, "view", plant)


_UNITS = (("_rad_s", "rad/s"), ("_rad", "rad"), ("_m_s", "m/s"), ("_mm", "mm"), ("_m", "m"), ("_nm", "N m"),
          ("_n_m", "N m"), ("_j", "J"), ("_pct", "%"), ("_hz", "Hz"), ("_s", "s"))


def _label(key: str) -> tuple[str, str]:
    for suffix, unit in _UNITS:
        if key.endswith(suffix):
            return key[: -len(suffix)].replace("_", " "), unit
    return key.replace("_", " "), ""


def _finish(plant, tr, summary: dict, *, out, plot, json_) -> None:
    if plot is not None:  # the plot first: a failed plot leaves no --out file
        from flexcontrol.viz.plotting import plot_trajectory, save_figure

        save_figure(plot_trajectory(_coordinates(plant), tr), plot)
    if out is not None:
        tr.save(out)
    summary = {"success": tr.success, "status": tr.status, "message": tr.message, "samples": len(tr),
               "final_time_s": float(tr.t[-1]) if len(tr) else 0.0, "out": None if out is None else str(out),
               **summary}
    if json_:
        typer.echo(to_json(summary))
    else:
        info(f"{tr.status}: {tr.message}" + (f"; wrote {out}" if out is not None else ""))
        _print_summary(summary)
    if not tr.success:
        raise typer.Exit(1)


def _print_summary(s: dict) -> None:
    head = [("status", s["status"], "")]
    for key in ("mode", "controller", "feedback", "plan", "plant", "design_model", "rate_hz", "horizon",
                "torque_limit", "final_time_s", "out"):
        if s.get(key) is not None:
            name, unit = _label(key)
            head.append((name, s[key], "N m" if key == "torque_limit" else unit))
    print_rows(head)
    for group in ("metrics", "tracking", "solver"):
        if s.get(group):
            print_rows([(*_label(k)[:1], v, _label(k)[1]) for k, v in s[group].items()
                        if not isinstance(v, (dict, str))], title=group)
