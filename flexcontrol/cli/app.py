"""The ``flexcontrol`` command line.

Every command prints data to stdout (``--json`` where the output is data), progress and
messages to stderr. Bad input ends with one line ``error: ...`` naming the field, value and
reason, and exit status 2; Ctrl-C ends with status 130. Output files are written atomically:
a failed command leaves no new or partial file behind.
"""

from __future__ import annotations

import json
import math
import signal
import sys
from pathlib import Path
from typing import Optional, Tuple

import typer

app = typer.Typer(
    name="flexcontrol",
    help="Model, simulate and control planar two-link flexible arms (SI units throughout).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

_STATE = {"quiet": False}


def fail(message: str) -> None:
    """Print a one-line error and exit with status 2."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(2)


def info(message: str) -> None:
    """A message on stderr, unless --quiet."""
    if not _STATE["quiet"]:
        typer.echo(message, err=True)


def quiet() -> bool:
    return _STATE["quiet"]


def _plain(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _plain(obj.tolist())
    if hasattr(obj, "item"):
        return _plain(obj.item())
    return obj


def to_json(obj, **kwargs) -> str:
    """Strict JSON for ``--json`` output: numpy values as numbers, non-finite numbers as null."""
    return json.dumps(_plain(obj), allow_nan=False, **kwargs)


def _version(value: bool):
    if value:
        from flexcontrol import __version__

        typer.echo(f"flexcontrol {__version__}")
        raise typer.Exit(0)


@app.callback()
def _main(quiet_: bool = typer.Option(False, "--quiet", "-q", help="Only print results and errors."),
          version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")):
    _STATE["quiet"] = quiet_


def load_arm(preset: Optional[str], params: Optional[Path]):
    """The arm selected by --preset / --params (default: the benchmark arm)."""
    from flexcontrol.model.arm import Arm

    if preset is not None and params is not None:
        fail("--preset and --params are exclusive (give one)")
    if params is not None:
        return Arm.from_file(params)
    return Arm.from_preset(preset or "deluca-siciliano-1991")


PresetOpt = typer.Option(None, "--preset", help="Built-in arm (default deluca-siciliano-1991).")
ParamsOpt = typer.Option(None, "--params", help="TOML parameter file (see 'flexcontrol params').")


@app.command("params")
def params_cmd(preset: Optional[str] = PresetOpt):
    """Print a preset as a TOML parameter file that --params accepts."""
    from flexcontrol.model.parameters import ArmParameters

    typer.echo(ArmParameters.from_preset(preset or "deluca-siciliano-1991").to_toml(), nl=False)


@app.command("modes")
def modes_cmd(preset: Optional[str] = PresetOpt, params: Optional[Path] = ParamsOpt,
              json_: bool = typer.Option(False, "--json", help="Print JSON.")):
    """Print the modal table: frequencies, tip values and integrals of each link's modes."""
    arm = load_arm(preset, params)
    links = []
    for i, m in enumerate(arm.modes, start=1):
        links.append({"link": i, "modes": [
            {"mode": j + 1, "frequency_hz": float(m.frequency_hz[j]), "omega_rad_s": float(m.omega[j]),
             "phi_e": float(m.phi_e[j]), "dphi_e": float(m.dphi_e[j]), "v": float(m.v[j]), "w": float(m.w[j])}
            for j in range(m.n)]})
    if json_:
        typer.echo(to_json({"links": links}, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"Clamped-mass modes of {arm.parameters.name}")
    for col in ("link", "mode", "f (Hz)", "omega (rad/s)", "phi_e (-)", "phi'_e (1/m)", "v (kg)", "w (kg m)"):
        t.add_column(col, justify="right")
    for lk in links:
        for md in lk["modes"]:
            t.add_row(str(lk["link"]), str(md["mode"]), f"{md['frequency_hz']:.4f}", f"{md['omega_rad_s']:.4f}",
                      f"{md['phi_e']:.4f}", f"{md['dphi_e']:.4f}", f"{md['v']:.5f}", f"{md['w']:.5f}")
    Console().print(t)


def _floats(text: str, n: int, field: str) -> list[float]:
    try:
        vals = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        fail(f"{field} must be {n} numbers (got {text!r})")
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        fail(f"{field} must be {n} finite numbers (got {text!r})")
    return vals


def _pair_values(values, field: str) -> list[float]:
    vals = [float(v) for v in values]
    if not all(math.isfinite(v) for v in vals):
        fail(f"{field} must be two finite numbers (got {vals})")
    return vals


_DESIGNS = ("pd", "place", "lqr", "dlqr", "lqg")
_MPCS = ("lmpc", "nmpc", "nmpc-rti")


@app.command("simulate")
def simulate_cmd(
    preset: Optional[str] = PresetOpt,
    params: Optional[Path] = ParamsOpt,
    q0: Optional[str] = typer.Option(None, "--q0", help="Initial coordinates 'th1 th2 d11 d12 d21 d22' (rad, m)."),
    qd0: Optional[str] = typer.Option(None, "--qd0", help="Initial rates (rad/s, m/s)."),
    torque: Optional[str] = typer.Option(None, "--torque", help="Torque PROFILE, e.g. 'pulse:0.2,0,0.5' (see docs)."),
    duration: Optional[float] = typer.Option(None, "--duration", help="Simulated time, s."),
    dt: Optional[float] = typer.Option(None, "--dt", help="Output step, s (default 1e-3)."),
    method: str = typer.Option("dop853", "--method", help="Integrator: dop853, rk4 or bdf."),
    rtol: float = typer.Option(1e-8, "--rtol", help="Relative tolerance."),
    controller: Optional[str] = typer.Option(
        None, "--controller",
        help="Closed loop: pd, place, lqr, dlqr, lqg, lmpc, nmpc or nmpc-rti; with --plan: the feedback (lqr or pd)."),
    target: Optional[Tuple[float, float]] = typer.Option(None, "--target", help="Joint set-point theta1 theta2 (rad) for --controller."),
    horizon: int = typer.Option(30, "--horizon", help="MPC horizon, samples."),
    rate: float = typer.Option(100.0, "--rate", help="MPC rate, Hz (designs run at 1 kHz)."),
    torque_limit: Optional[Tuple[float, float]] = typer.Option(None, "--torque-limit", help="MPC torque limits u1 u2, N m."),
    plan: Optional[Path] = typer.Option(None, "--plan", help="Plan file from 'flexcontrol plan' (feedforward + feedback)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Trajectory file (.npz or .csv)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Also write a plot (.png/.pdf)."),
    json_: bool = typer.Option(False, "--json", help="Print the outcome as JSON."),
):
    """Simulate the nonlinear arm: open loop under a torque PROFILE, closed loop under a
    designed controller or MPC (--controller, --target), or a plan (--plan).

    PROFILE terms (N m, s), joined with '+': zero | const:U1,U2 | step:U1,U2,T0 |
    pulse:U1,U2,T[,T0] (bang-bang +U for T then -U for T) | csv:FILE (rows t,u1,u2, held).
    """
    from flexcontrol.sim.simulator import simulate
    from flexcontrol.sim.profiles import TorqueProfile

    arm = load_arm(preset, params)
    if out is not None and out.suffix not in (".npz", ".csv"):
        fail(f"--out must end in .npz or .csv (got {str(out)!r})")
    if plot is not None and plot.suffix not in (".png", ".pdf", ".svg"):
        fail(f"--plot must end in .png, .pdf or .svg (got {str(plot)!r})")
    extra: dict = {}
    if plan is not None:
        from flexcontrol.planning.inversion import FeedforwardPlan, feedback_gain, track_plan

        kind = controller or "lqr"
        if kind not in ("lqr", "pd"):
            fail(f"--controller with --plan must be 'lqr' or 'pd' (got {kind!r})")
        fp = FeedforwardPlan.load(plan)
        if fp.x_ref.shape[1] != 2 * arm.nq:
            fail(f"--plan {str(plan)!r} has {fp.x_ref.shape[1]} states; the arm has {2 * arm.nq}")
        settle = 0.5 if duration is None else duration - fp.duration
        if settle < 0:
            fail(f"--duration must cover the plan ({fp.duration:.4g} s) (got {duration})")
        tr, err = track_plan(arm, fp, feedback_gain(arm, fp, kind), settle=settle)
        extra = {"plan_method": fp.method, "feedback": kind, **{f"{k}_m": v for k, v in err.items()}}
    elif controller is not None:
        if duration is None:
            fail("--duration is required")
        if target is None:
            fail("--target is required with --controller")
        tgt = _pair_values(target, "--target")
        start = _floats(q0, arm.nq, "--q0")[:2] if q0 else [0.0, 0.0]
        if controller in _DESIGNS:
            from flexcontrol.cli.linear import _make_design
            from flexcontrol.design.metrics import Manoeuvre, evaluate

            d = _make_design(arm, controller, tuple(tgt), (2.0, 1.0), (0.3, 0.05), None)
            r = evaluate(arm, d, Manoeuvre(start=tuple(start), target=tuple(tgt), duration=duration,
                                           window=min(1.0, duration / 2)))
            tr = r.trajectory
            extra = {"controller": controller, "metrics": r.metrics}
        elif controller in _MPCS:
            from flexcontrol.cli.mpc import run_mpc

            if q0:
                fail("--q0 is not used with MPC (the manoeuvre starts at rest at 0)")
            lim = None
            if torque_limit is not None:
                lim = tuple(_pair_values(torque_limit, "--torque-limit"))
                if min(lim) <= 0:
                    fail(f"--torque-limit must be two torques > 0 in N m (got {list(lim)})")
            tr, _, _, m = run_mpc(arm, controller, horizon=horizon, rate=rate, torque_limit=lim,
                                  target=tuple(tgt), duration=duration)
            extra = {"controller": controller, "metrics": m}
        else:
            fail(f"--controller must be one of {', '.join(_DESIGNS + _MPCS)} (got {controller!r})")
    else:
        if duration is None:
            fail("--duration is required")
        if out is None:
            fail("--out is required")
        q = _floats(q0, arm.nq, "--q0") if q0 else [0.0] * arm.nq
        qd = _floats(qd0, arm.nq, "--qd0") if qd0 else None
        prof = TorqueProfile.parse(torque) if torque else None
        tr = simulate(arm, q, qd, duration=duration, torque=prof, dt=dt, method=method, rtol=rtol)
    if out is not None:
        tr.save(out)
    if plot is not None:
        from flexcontrol.viz.plotting import plot_trajectory, save_figure

        save_figure(plot_trajectory(arm, tr), plot)
    summary = {"success": tr.success, "status": tr.status, "message": tr.message,
               "out": None if out is None else str(out), "samples": len(tr),
               "wall_time_s": tr.info.get("wall_time_s"), **extra}
    if json_:
        typer.echo(to_json(summary))
    else:
        info(f"{tr.status}: {tr.message}" + (f"; wrote {out}" if out is not None else ""))
        for k, v in extra.items():
            if isinstance(v, dict):
                for kk, vv in v.items():
                    typer.echo(f"{kk}: {vv}")
            elif k.endswith("_m"):
                typer.echo(f"{k}: {v:.4g}")
    if not tr.success:
        raise typer.Exit(1)


def _register_extensions() -> None:
    """Add the command groups of the design, planning and study modules."""
    import importlib

    for mod in ("flexcontrol.cli.linear", "flexcontrol.cli.plan", "flexcontrol.cli.mpc", "flexcontrol.cli.animate", "flexcontrol.cli.study",
                "flexcontrol.cli.export"):
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as err:
            if err.name == mod:
                continue
            raise
        m.register(app)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, mapping errors to one line and exit status 2."""
    from flexcontrol.errors import FlexcontrolError

    _register_extensions()
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        rc = app(args=argv, standalone_mode=False)
    except typer.Exit as e:
        if e.exit_code == 130:  # the command line layer turned Ctrl-C into an abort
            typer.echo("interrupted", err=True)
        return e.exit_code
    except typer.Abort:
        typer.echo("interrupted", err=True)
        return 130
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        return 130
    except FlexcontrolError as err:
        typer.echo(f"error: {err}", err=True)
        return 2
    except (ValueError, TypeError) as err:
        typer.echo(f"error: {str(err).splitlines()[0] if str(err) else type(err).__name__}", err=True)
        return 2
    except OSError as err:
        typer.echo(f"error: {err}", err=True)
        return 2
    except typer.TyperException as err:  # usage errors: unknown command, bad option value
        msg = err.format_message() if hasattr(err, "format_message") else str(err)
        typer.echo(f"error: {' '.join(msg.split())}", err=True)
        return 2
    if rc == 130:  # Ctrl-C, turned into an abort status by the command-line layer
        typer.echo("interrupted", err=True)
    return rc if isinstance(rc, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
