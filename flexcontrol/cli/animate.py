"""The ``flexcontrol animate`` command: a GIF or MP4 of a stored trajectory.

::

    flexcontrol simulate --duration 3 --torque pulse:0.2,0.05,0.5 --out run.npz
    flexcontrol animate run.npz -o run.gif --fps 25 --speed 0.5

The trajectory is drawn on the plant it was simulated on: ``simulate --out`` records the plant's
model kind and its coordinates (so its modes per link), and the plant is rebuilt from the arm of
``--preset`` / ``--params`` (which must be the one the trajectory was computed for) as
``simulate --plant`` would build it, e.g. ``exact:3`` for a closed-loop run on the default plant.
``--plant SPEC`` names the plant instead (needed for a plant from a parameter file with unequal
mode counts, or a file that records no plant). Bad input ends with one ``error:`` line and exit
status 2; the output file is written atomically.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Optional

import typer

from flexcontrol.cli.common import ParamsOpt, PresetOpt, fail, info, load_arm, nonblank, output_file


def _mode_counts(names) -> tuple[int, int] | None:
    """Modes per link read from the coordinate names ``theta1, theta2, delta11, ..., delta21, ...``
    (None unless the names follow that pattern exactly)."""
    names = tuple(names)
    if names[:2] != ("theta1", "theta2"):
        return None
    counts = [0, 0]
    for name in names[2:]:
        m = re.fullmatch(r"delta([12])([1-9][0-9]*)", name)
        if m is None:
            return None
        link, j = int(m.group(1)) - 1, int(m.group(2))
        if j != counts[link] + 1 or (link == 0 and counts[1]):
            return None
        counts[link] = j
    return (counts[0], counts[1]) if min(counts) >= 1 else None


def _describe(arm) -> str:
    return f"{arm.model}, {'+'.join(str(m.n) for m in arm.modes)} modes"


def trajectory_plant(arm, tr, path: Path, spec: Optional[str] = None):
    """The plant ``tr`` (read from ``path``) was simulated on, built from ``arm``'s parameters.

    ``spec`` (``--plant``) names it; otherwise the model kind and mode counts the file records
    give it (the arm itself when they are the arm's). A file that records no plant is drawn on
    the arm only if it has the arm's number of coordinates (and that is said on stderr); anything
    else is a one-line error naming the file, its coordinate count and the reason.
    """
    from flexcontrol.errors import InputError
    from flexcontrol.model import MODELS, plant_from_spec

    nq = tr.q.shape[1]
    where = f"trajectory file {str(path)!r}"
    if spec is not None:
        try:
            plant = plant_from_spec(arm, spec)
        except InputError as err:
            fail(str(err))
        if plant.nq != nq:
            fail(f"{where} has {nq} coordinates per sample, but --plant {spec!r} ({_describe(plant)}) has {plant.nq}")
        return plant
    kind = tr.info.get("model") if isinstance(tr.info, dict) else None
    counts = _mode_counts(tr.names)
    own = tuple(m.n for m in arm.modes)
    if kind in MODELS and counts is not None:
        if kind == arm.model and counts == own:
            return arm
        if counts == own:
            return plant_from_spec(arm, kind)
        if counts[0] == counts[1]:
            return plant_from_spec(arm, f"{kind}:{counts[0]}")
        fail(f"{where} has {nq} coordinates per sample ({kind} model, {counts[0]}+{counts[1]} modes): no plant of "
             f"the arm ({'+'.join(map(str, own))} modes) has these mode counts; give the plant's parameter file with "
             "--plant FILE.toml or the arm's with --params")
    if nq == arm.nq:
        info(f"note: {where} records no plant (model kind and mode counts); drawn on the arm ({_describe(arm)}), "
             f"whose {nq} coordinates it has")
        return arm
    fail(f"{where} has {nq} coordinates per sample and records no plant (model kind and mode counts), and the "
         f"arm ({_describe(arm)}) has {arm.nq}; give the plant with --plant SPEC (as for 'simulate --plant')")


def animate_cmd(
    trajectory: Path = typer.Argument(..., help="Trajectory file (.npz or .csv, as written by 'simulate --out')."),
    out: Path = typer.Option(..., "--out", "-o", help="Animation to write: .gif, or .mp4 (needs ffmpeg)."),
    fps: float = typer.Option(30.0, "--fps", help="Frames per second of video."),
    speed: float = typer.Option(1.0, "--speed", help="Seconds of motion per second of video."),
    no_trace: bool = typer.Option(False, "--no-trace", help="Do not draw the tip path."),
    title: Optional[str] = typer.Option(None, "--title", help="Title (default: the arm's name)."),
    plant_spec: Optional[str] = typer.Option(
        None, "--plant", help="Plant the trajectory was simulated on, as for 'simulate --plant' (default: the plant "
                              "the file records)."),
    preset: Optional[str] = PresetOpt,
    params: Optional[Path] = ParamsOpt,
):
    """Animate a trajectory: the deformed arm, hubs, payload and the tip path."""
    from flexcontrol.viz.animation import FORMATS, animate
    from flexcontrol.errors import InputError
    from flexcontrol.sim.trajectory import Trajectory

    nonblank(title=title, plant=plant_spec, preset=preset)
    output_file("--out", out, tuple(FORMATS))
    for opt, v in (("--fps", fps), ("--speed", speed)):
        if not math.isfinite(v) or v <= 0:
            fail(f"{opt} must be a finite number > 0 (got {v})")
    arm = load_arm(preset, params)
    try:
        tr = Trajectory.load(trajectory)
        plant = trajectory_plant(arm, tr, trajectory, plant_spec)
        animate(plant, tr, out, fps=fps, speed=speed, trace=not no_trace, title=title)
    except InputError as err:
        fail(str(err))
    info(f"wrote {out}")


def register(app: typer.Typer) -> None:
    """Add the ``animate`` command to the flexcontrol CLI."""
    app.command("animate")(animate_cmd)
