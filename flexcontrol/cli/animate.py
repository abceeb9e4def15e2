"""The ``flexcontrol animate`` command: a GIF or MP4 of a stored trajectory.

::

    flexcontrol simulate --duration 3 --torque pulse:0.2,0.05,0.5 --out run.npz
    flexcontrol animate run.npz -o run.gif --fps 25 --speed 0.5

The arm (``--preset`` / ``--params``) must be the one the trajectory was computed for. Bad input
ends with one ``error:`` line and exit status 2; the output file is written atomically.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer

from flexcontrol.cli.common import ParamsOpt, PresetOpt, fail, info, load_arm, nonblank, output_file


def animate_cmd(
    trajectory: Path = typer.Argument(..., help="Trajectory file (.npz or .csv, as written by 'simulate --out')."),
    out: Path = typer.Option(..., "--out", "-o", help="Animation to write: .gif, or .mp4 (needs ffmpeg)."),
    fps: float = typer.Option(30.0, "--fps", help="Frames per second of video."),
    speed: float = typer.Option(1.0, "--speed", help="Seconds of motion per second of video."),
    no_trace: bool = typer.Option(False, "--no-trace", help="Do not draw the tip path."),
    title: Optional[str] = typer.Option(None, "--title", help="Title (default: the arm's name)."),
    preset: Optional[str] = PresetOpt,
    params: Optional[Path] = ParamsOpt,
):
    """Animate a trajectory: the deformed arm, hubs, payload and the tip path."""
    from flexcontrol.viz.animation import FORMATS, animate
    from flexcontrol.errors import InputError
    from flexcontrol.sim.trajectory import Trajectory

    nonblank(title=title, preset=preset)
    output_file("--out", out, tuple(FORMATS))
    for opt, v in (("--fps", fps), ("--speed", speed)):
        if not math.isfinite(v) or v <= 0:
            fail(f"{opt} must be a finite number > 0 (got {v})")
    arm = load_arm(preset, params)
    try:
        tr = Trajectory.load(trajectory)
        animate(arm, tr, out, fps=fps, speed=speed, trace=not no_trace, title=title)
    except InputError as err:
        fail(str(err))
    info(f"wrote {out}")


def register(app: typer.Typer) -> None:
    """Add the ``animate`` command to the flexcontrol CLI."""
    app.command("animate")(animate_cmd)
