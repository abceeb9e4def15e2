"""Helpers every command module shares: one-line errors, messages, a heartbeat for long work,
strict JSON, arm loading, number parsing and human-readable tables (4 significant figures, units
in the headers)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import threading
import time
from pathlib import Path
from typing import Optional

import typer

_STATE = {"quiet": False}


#: Longest error or warning line printed (characters, its ``error: `` prefix included); longer
#: messages are shortened in the middle.
MAX_MESSAGE = 300


def one_line(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text`` on one line of at most ``limit`` characters (the middle elided).

    Examples
    --------
    >>> one_line("a\\nb   c")
    'a b c'
    >>> len(one_line("x" * 1000))
    300
    """
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit // 2 - 3] + " ... " + s[-(limit - limit // 2 - 2):]


def error_line(message: str) -> str:
    """``error: MESSAGE`` on one line of at most :data:`MAX_MESSAGE` characters."""
    return "error: " + one_line(message, MAX_MESSAGE - len("error: "))


def fail(message: str) -> None:
    """Print a one-line error (:func:`error_line`) and exit with status 2."""
    typer.echo(error_line(message), err=True)
    raise typer.Exit(2)


def info(message: str) -> None:
    """A message on stderr, unless --quiet."""
    if not _STATE["quiet"]:
        typer.echo(message, err=True)


def quiet() -> bool:
    return _STATE["quiet"]


#: Environment variable: seconds between heartbeat lines (0: none).
HEARTBEAT_ENV = "FLEXCONTROL_HEARTBEAT"
#: Seconds between heartbeat lines unless :data:`HEARTBEAT_ENV` says otherwise.
HEARTBEAT_INTERVAL = 10.0


def heartbeat_interval() -> float:
    """Seconds between heartbeat lines: :data:`HEARTBEAT_ENV` if set (0 disables), else
    :data:`HEARTBEAT_INTERVAL`; a value that is not a finite number >= 0 is an error."""
    text = os.environ.get(HEARTBEAT_ENV)
    if text is None or not text.strip():
        return HEARTBEAT_INTERVAL
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0:
        fail(f"{HEARTBEAT_ENV} must be a number of seconds >= 0 (0: no heartbeat) (got {text!r})")
    return value


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


@contextlib.contextmanager
def heartbeat(label: str):
    """Print ``LABEL: still working (N s elapsed)`` on stderr every :func:`heartbeat_interval`
    seconds while the block runs, when stderr is not a terminal (a pipe or a log file, where no
    progress bar is drawn) and not with --quiet.

    The lines come from a daemon thread that waits on an event: leaving the block (normally, on
    an error, Ctrl-C or SIGTERM, which are raised in the main thread as before) sets the event
    and waits for a line being written, so no heartbeat follows the block's end and the
    command's result. Nested blocks keep the outer heartbeat only.

    Examples
    --------
    >>> with heartbeat("plan"):
    ...     pass
    """
    interval = heartbeat_interval()
    if interval == 0 or quiet() or _STATE.get("heartbeat") or _is_terminal(sys.stderr):
        yield
        return
    stop, lock = threading.Event(), threading.Lock()
    start = time.monotonic()

    def beat() -> None:
        k = 1
        while not stop.wait(max(0.0, start + k * interval - time.monotonic())):
            with lock:
                if stop.is_set():
                    return
                try:
                    sys.stderr.write(f"{label}: still working ({time.monotonic() - start:.0f} s elapsed)\n")
                    sys.stderr.flush()
                except (OSError, ValueError):  # stderr closed: nothing more to say
                    return
            k = max(k + 1, math.floor((time.monotonic() - start) / interval) + 1)

    thread = threading.Thread(target=beat, name=f"flexcontrol-heartbeat-{label}", daemon=True)
    _STATE["heartbeat"] = True
    thread.start()
    try:
        yield
    finally:
        stop.set()
        _STATE["heartbeat"] = False
        with lock:  # a line being written ends before the block does
            pass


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


def load_arm(preset: Optional[str], params: Optional[Path]):
    """The arm selected by --preset / --params (default: the benchmark arm)."""
    from flexcontrol.model.arm import Arm

    nonblank(preset=preset)
    if preset is not None and params is not None:
        fail("--preset and --params are exclusive (give one)")
    if params is not None:
        input_file("--params", params)
        return Arm.from_file(params)
    return Arm.from_preset(preset or "deluca-siciliano-1991")


def nonblank(**options) -> None:
    """Fail on the first text option (keyword: the option without its dashes, ``_`` for ``-``)
    given an empty or blank value: an empty value is never read as a default."""
    for name, value in options.items():
        if value is not None and not str(value).strip():
            fail(f"--{name.replace('_', '-')} must not be empty (got {value!r})")


def input_file(option: str, path: Optional[Path]) -> None:
    """Fail unless ``path`` (an input file option) names an existing file (an empty value reaches
    the command as ``'.'``, a folder)."""
    if path is None:
        return
    if not str(path).strip() or path.is_dir():
        fail(f"{option} must be a file (got {str(path)!r}, a folder or an empty value)")
    if not path.exists():
        fail(f"{option} file {str(path)!r} cannot be read (it does not exist)")
    from flexcontrol.checks import regular_file

    regular_file(f"{option} file", path)  # a pipe or a device is refused before it is opened


def distinct_files(outputs, inputs) -> None:
    """Fail before any computation when an output file is one of the input files (each a list of
    ``(option, path)``, path None for an option not given): writing it would replace the input.
    Paths are compared as files (links followed) when both exist, else as resolved paths."""
    for out_opt, out in outputs:
        for in_opt, src in inputs:
            if out is not None and src is not None and _same_file(Path(out), Path(src)):
                fail(f"{out_opt} {str(out)!r} is the {in_opt} input file; write the result to another file "
                     "(the input is left unchanged)")


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
        return a.resolve() == b.resolve()
    except (OSError, RuntimeError):
        return False


def output_file(option: str, path: Optional[Path], suffixes: tuple[str, ...]) -> None:
    """Check an output path before any computation: its suffix, an existing folder, not a folder."""
    if path is None:
        return
    if path.suffix not in suffixes:  # as written: numpy adds .npz to a name ending in .NPZ
        listed = f"{', '.join(suffixes[:-1])} or {suffixes[-1]}" if len(suffixes) > 1 else suffixes[0]
        fail(f"{option} must end in {listed} (got {str(path)!r})")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        fail(f"{option} folder {str(folder)!r} does not exist")
    if path.is_dir():
        fail(f"{option} {str(path)!r} is a folder")
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        fail(f"{option} {str(path)!r} is not writable")



def floats(text: str, n, field: str) -> list[float]:
    """Parse ``text`` ('a b c' or 'a,b,c') as ``n`` finite numbers (``n`` an int or a tuple of allowed counts)."""
    counts = (n,) if isinstance(n, int) else tuple(n)
    want = " or ".join(str(k) for k in counts)
    if not text or not text.strip():
        fail(f"{field} must be {want} numbers (got {text!r})")
    try:
        vals = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        fail(f"{field} must be {want} numbers (got {text!r})")
    if len(vals) not in counts or not all(math.isfinite(v) for v in vals):
        fail(f"{field} must be {want} finite numbers (got {text!r})")
    return vals


def pair(values, field: str, *, positive: bool = False) -> tuple[float, float]:
    """Two finite numbers from a two-valued option (``positive``: both > 0)."""
    vals = tuple(float(v) for v in values)
    if len(vals) != 2 or not all(math.isfinite(v) for v in vals):
        fail(f"{field} must be two finite numbers (got {list(vals)})")
    if positive and min(vals) <= 0:
        fail(f"{field} must be two numbers > 0 (got {list(vals)})")
    return vals


def joint_target(arm, values, option: str = "--target") -> tuple[float, float]:
    """A joint set-point option (theta1 theta2, rad): two finite angles within ``arm``'s joint
    ranges and at most :data:`flexcontrol.checks.MAX_ANGLE` in magnitude (an InputError naming
    the option otherwise)."""
    from flexcontrol.checks import joint_angles

    lim = arm.parameters.limits
    return joint_angles(option, pair(values, option), (lim.theta1, lim.theta2))


def fmt(v, digits: int = 4) -> str:
    """A number to ``digits`` significant figures; lists element-wise; None/inf/nan spelt out."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (list, tuple)):
        return " ".join(fmt(x, digits) for x in v)
    if isinstance(v, (int, float)):
        if isinstance(v, float) and math.isnan(v):
            return "n/a"
        if isinstance(v, float) and math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if isinstance(v, int):
            return str(v)
        return f"{v:.{digits}g}"
    if hasattr(v, "tolist"):
        return fmt(v.tolist(), digits)
    return str(v)


def print_rows(rows, *, title: str | None = None) -> None:
    """Print ``(label, value, unit)`` rows as an aligned two-column table on stdout."""
    rows = [(str(k), fmt(v), u or "") for k, v, u in rows]
    if title:
        typer.echo(title)
    w = max((len(k) for k, _, _ in rows), default=0)
    for k, v, u in rows:
        typer.echo(f"  {k:<{w}}  {v}{(' ' + u) if u else ''}")


PresetOpt = typer.Option(None, "--preset", help="Built-in arm (default deluca-siciliano-1991).")
ParamsOpt = typer.Option(None, "--params", help="TOML parameter file (see 'flexcontrol params').")
JsonOpt = typer.Option(False, "--json", help="Print the result as strict JSON.")


def register_modules(target: typer.Typer, modules) -> None:
    """Let each command module in ``modules`` add its commands to ``target`` (``module.register(target)``);
    a module that is not installed is skipped."""
    import importlib

    for mod in modules:
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as err:
            if err.name == mod:
                continue
            raise
        m.register(target)
