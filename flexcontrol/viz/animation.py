"""Animations of a trajectory: the deformed arm, its hubs and payload, and the tip trace.

:func:`animate` writes an animated GIF (matplotlib's Pillow writer, always available) or an MP4
(matplotlib's FFmpeg writer; needs the ``ffmpeg`` program). Frames are sampled from the
trajectory at ``fps`` frames per second of video and ``speed`` seconds of motion per second of
video, interpolated linearly between the trajectory's samples. The file is written atomically:
on any failure no new or partial file is left.

Examples
--------
>>> import tempfile, numpy as np
>>> from pathlib import Path
>>> from flexcontrol import Arm, simulate
>>> arm = Arm.from_preset()
>>> tr = simulate(arm, np.zeros(6), duration=0.2, torque="pulse:0.2,0.05,0.1")
>>> out = animate(arm, tr, Path(tempfile.mkdtemp()) / "arm.gif", fps=10)
>>> out.suffix, out.stat().st_size > 0
('.gif', True)
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np

from flexcontrol.checks import positive
from flexcontrol.errors import InputError
from flexcontrol.io import atomic_path

__all__ = ["animate", "FORMATS", "frame_times"]

#: Output formats by file suffix.
FORMATS = {".gif": "GIF (Pillow)", ".mp4": "MP4 (FFmpeg)"}

#: Largest number of frames of one animation (a guard against a mistyped fps or speed).
MAX_FRAMES = 20_000


def frame_times(t: np.ndarray, *, fps: float = 30.0, speed: float = 1.0) -> np.ndarray:
    """Times of the frames (s of motion): ``fps`` frames per video second, ``speed`` x real time.

    The first and the last sample of ``t`` are always frames.

    Examples
    --------
    >>> frame_times(np.linspace(0.0, 1.0, 1001), fps=4).tolist()
    [0.0, 0.25, 0.5, 0.75, 1.0]
    """
    fps = positive("fps", fps)
    speed = positive("speed", speed)
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) == 0:
        raise InputError("trajectory.t", t.shape, "must be a non-empty time series")
    t0, t1 = float(t[0]), float(t[-1])
    step = speed / fps
    n = int(math.floor((t1 - t0) / step + 1e-9)) + 1
    if n > MAX_FRAMES:
        raise InputError("fps", fps, f"gives {n} frames at speed {speed:g} (at most {MAX_FRAMES}; "
                         "lower fps or raise speed)")
    times = t0 + step * np.arange(n)
    if t1 - times[-1] > 1e-9 * max(1.0, abs(t1)):
        times = np.append(times, t1)
    return times


def _interp(t, values, times):
    return np.stack([np.interp(times, t, values[:, j]) for j in range(values.shape[1])], axis=1)


def _writer(path: Path, fps: float):
    from matplotlib import animation

    suffix = path.suffix.lower()
    if suffix == ".gif":
        return animation.PillowWriter(fps=fps), "gif"
    if suffix == ".mp4":
        if not animation.FFMpegWriter.isAvailable() or shutil.which("ffmpeg") is None:
            raise InputError("path", str(path), "asks for MP4, which needs the ffmpeg program (not found); "
                             "install ffmpeg or write a .gif")
        return animation.FFMpegWriter(fps=fps, codec="h264", extra_args=["-pix_fmt", "yuv420p"]), "mp4"
    raise InputError("path", str(path), f"must end in one of {', '.join(FORMATS)} (animation format)")


def animate(arm, trajectory, path, *, fps: float = 30.0, speed: float = 1.0, trace: bool = True,
            title: str | None = None) -> Path:
    """Write an animation of ``trajectory`` on ``arm`` to ``path`` (GIF or MP4, by suffix).

    Parameters
    ----------
    arm : Arm
        The arm the trajectory was computed for (its modes shape the links).
    trajectory : Trajectory
        Time series ``t`` (s) and coordinates ``q`` (rad, m), e.g. from :func:`flexcontrol.simulate`
        or :meth:`Trajectory.load`.
    path : path
        Output file, ``.gif`` or ``.mp4``.
    fps : float
        Frames per second of video.
    speed : float
        Seconds of motion per second of video (2: twice as fast as real time).
    trace : bool
        Draw the path of the tip up to the current frame.
    title : str, optional
        Title above the plot (default: the arm's name); the current time is shown beneath it.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InputError
        For an unknown format, MP4 without ffmpeg, a trajectory of another arm, or bad
        ``fps``/``speed``.
    """
    from flexcontrol.model.arm import Arm
    from flexcontrol.viz.plotting import pyplot

    if not isinstance(arm, Arm):
        raise InputError("arm", type(arm).__name__, "must be an Arm")
    path = Path(path)
    fps = positive("fps", fps)
    speed = positive("speed", speed)
    writer, fmt = _writer(path, fps)
    t = np.asarray(getattr(trajectory, "t", None), dtype=float)
    q = np.asarray(getattr(trajectory, "q", None), dtype=float)
    if q.ndim != 2 or q.shape[1] != arm.nq:
        raise InputError("trajectory.q", q.shape, f"must have {arm.nq} coordinates per sample (the arm's: "
                         f"{arm.parameters.n_modes[0]} + {arm.parameters.n_modes[1]} modes)")
    if t.shape != (len(q),) or not np.all(np.isfinite(t)) or not np.all(np.isfinite(q)):
        raise InputError("trajectory", f"{len(t)} times, {len(q)} states", "must have one finite state per time")
    times = frame_times(t, fps=fps, speed=speed)
    qf = _interp(t, q, times)
    pts = arm.link_points(qf)  # (F, 2, P, 2)
    tips = pts[:, 1, -1, :]
    reach = float(sum(arm.lengths))

    plt = pyplot()
    fig, artists = _scene(plt, reach, title if title is not None else arm.parameters.name)
    try:
        with atomic_path(path, suffix=f".tmp{path.suffix.lower()}") as tmp:
            with writer.saving(fig, str(tmp), dpi=100):
                for k in range(len(times)):
                    _draw_frame(artists, pts[k], tips[: k + 1] if trace else None, times[k])
                    writer.grab_frame()
    finally:
        plt.close(fig)
    return path


def _scene(plt, reach: float, title: str):
    """The figure and the artists of one frame: links, hubs, payload, tip trace and clock."""
    fig, ax = plt.subplots(figsize=(6.4, 5.4), dpi=100)
    pad = 0.1 * reach
    ax.set(xlim=(-reach - pad, reach + pad), ylim=(-reach - pad, reach + pad), aspect="equal",
           xlabel="x (m)", ylabel="y (m)")
    ax.grid(True, alpha=0.3)
    ax.set_title(title, fontsize=10)
    (trace_line,) = ax.plot([], [], color="#d62728", lw=1.0, alpha=0.8, label="tip path")
    (link1,) = ax.plot([], [], color="#1f77b4", lw=3.0, solid_capstyle="round", label="link 1")
    (link2,) = ax.plot([], [], color="#2ca02c", lw=3.0, solid_capstyle="round", label="link 2")
    ax.plot([0.0], [0.0], "s", color="k", ms=10, label="hub 1")
    (hub2,) = ax.plot([], [], "o", color="k", ms=8, label="hub 2")
    (payload,) = ax.plot([], [], "o", color="#ff7f0e", ms=9, mec="k", label="payload")
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9, family="monospace")
    ax.legend(loc="lower right", fontsize=7)
    return fig, {"trace": trace_line, "link1": link1, "link2": link2, "hub2": hub2, "payload": payload,
                 "clock": clock}


def _draw_frame(a: dict, pts: np.ndarray, trace, t: float) -> None:
    """Update the artists ``a`` to the link points ``pts`` (2, P, 2), m, at time ``t`` (s)."""
    a["link1"].set_data(pts[0, :, 0], pts[0, :, 1])
    a["link2"].set_data(pts[1, :, 0], pts[1, :, 1])
    a["hub2"].set_data(pts[0, -1:, 0], pts[0, -1:, 1])
    a["payload"].set_data(pts[1, -1:, 0], pts[1, -1:, 1])
    if trace is not None:
        a["trace"].set_data(trace[:, 0], trace[:, 1])
    a["clock"].set_text(f"t = {t:7.3f} s")
