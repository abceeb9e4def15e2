"""Validation helpers shared by every layer: one-line errors naming field, value and reason.

Examples
--------
>>> positive("duration", 2)
2.0
>>> positive("duration", -1)
Traceback (most recent call last):
...
flexcontrol.errors.InputError: duration must be a finite number > 0 (got -1)
"""

from __future__ import annotations

import math
import stat
from pathlib import Path

import numpy as np

from flexcontrol.errors import InputError

__all__ = ["number", "positive", "nonnegative", "integer", "finite_vector", "regular_file", "joint_angles",
           "json_text", "MAX_ANGLE", "MAX_JSON_DEPTH"]

#: Largest joint angle accepted as a set-point, rad (about 160 000 turns). Beyond it the spacing
#: of doubles exceeds 1e-10 rad, so a set-point can no longer be told apart from its neighbours
#: to the precision the controllers settle to; a larger value is a typing error, not a target.
MAX_ANGLE = 1e6
#: Deepest nesting of arrays and tables accepted in a JSON text read from a file (plans,
#: trajectories, results, timings). The files flexcontrol writes nest at most 5 levels; Python's
#: parser recurses once per level, so an unbounded depth ends in a RecursionError.
MAX_JSON_DEPTH = 32


def _is_number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating))


def number(name: str, value, *, error=InputError) -> float:
    """``value`` as a float if it is a finite real number (not a bool)."""
    if not _is_number(value):
        raise error(name, value, "must be a number")
    if not math.isfinite(value):
        raise error(name, value, "must be finite")
    return float(value)


def positive(name: str, value, *, error=InputError, reason: str = "must be a finite number > 0") -> float:
    """``value`` as a float if it is a finite number > 0, else ``error(name, value, reason)``."""
    if not _is_number(value) or not math.isfinite(value) or value <= 0:
        raise error(name, value, reason)
    return float(value)


def nonnegative(name: str, value, *, error=InputError) -> float:
    """``value`` as a float if it is a finite number >= 0."""
    if not _is_number(value) or not math.isfinite(value) or value < 0:
        raise error(name, value, "must be a finite number >= 0")
    return float(value)


def integer(name: str, value, *, low: int = 1, high: int | None = None, error=InputError) -> int:
    """``value`` if it is an integer in ``[low, high]`` (``high`` None: no upper bound)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low or (
            high is not None and value > high):
        rng = f">= {low}" if high is None else f"between {low} and {high}"
        raise error(name, value, f"must be an integer {rng}")
    return int(value)


def finite_vector(name: str, value, n: int, *, error=InputError) -> np.ndarray:
    """``value`` as a float array of shape (n,) with finite entries (a copy)."""
    try:
        arr = np.array(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise error(name, value, f"must be {n} finite numbers") from None
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise error(name, arr.tolist() if arr.size < 20 else arr.shape, f"must be {n} finite numbers")
    return arr


_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def regular_file(name: str, path, *, error=InputError) -> Path:
    """``path`` as a :class:`~pathlib.Path` if it names an existing regular file (symbolic links
    followed). A named pipe, a device or a socket is refused without being opened: reading one
    may block for ever or never end.

    Examples
    --------
    >>> regular_file("params", "/dev/null")
    Traceback (most recent call last):
    ...
    flexcontrol.errors.InputError: params must be a regular file, not a character device (got '/dev/null')
    """
    p = Path(path)
    try:
        mode = p.stat().st_mode
    except OSError as err:
        raise error(name, str(p), f"cannot be read ({err.strerror or type(err).__name__})") from None
    if not stat.S_ISREG(mode):
        kind = next((what for test, what in _KINDS if test(mode)), "a special file")
        raise error(name, str(p), f"must be a regular file, not {kind}")
    return p


def joint_angles(name: str, value, ranges, *, error=InputError) -> tuple[float, float]:
    """``value`` as two joint angles (rad) if each is finite, within ``ranges`` (``[(lo, hi),
    (lo, hi)]``, rad; infinite ends allowed) and at most :data:`MAX_ANGLE` in magnitude.

    Examples
    --------
    >>> joint_angles("target", (0.5, 0.5), [(-math.inf, math.inf), (-math.pi, math.pi)])
    (0.5, 0.5)
    >>> joint_angles("target", (0.0, 4.0), [(-math.inf, math.inf), (-math.pi, math.pi)])
    Traceback (most recent call last):
    ...
    flexcontrol.errors.InputError: target theta2 must lie within the joint range [-3.142, 3.142] rad (got 4.0)
    """
    vals = finite_vector(name, value, 2, error=error)
    for j, (v, (lo, hi)) in enumerate(zip(vals, ranges), start=1):
        if not lo <= v <= hi:
            raise error(f"{name} theta{j}", float(v), f"must lie within the joint range [{lo:.4g}, {hi:.4g}] rad")
        if abs(v) > MAX_ANGLE:
            raise error(f"{name} theta{j}", float(v), f"must be at most {MAX_ANGLE:g} rad in magnitude (a set-point, "
                                                       "not a count of turns)")
    return float(vals[0]), float(vals[1])


def npz_shapes(path) -> dict:
    """``{member: (shape, dtype)}`` of an ``.npz`` archive, read from each ``.npy`` header alone
    (a few hundred bytes decompressed per member): an archive whose arrays would unpack to more
    than it should is refused before its data is decompressed.

    Raises
    ------
    OSError, ValueError, zipfile.BadZipFile
        If the archive or a header cannot be read.

    Examples
    --------
    >>> import io, tempfile, os
    >>> f = os.path.join(tempfile.mkdtemp(), "a.npz")
    >>> np.savez_compressed(f, t=np.zeros(5), x=np.zeros((5, 4), dtype=np.float32))
    >>> {k: (s, str(d)) for k, (s, d) in sorted(npz_shapes(f).items())}
    {'t': ((5,), 'float64'), 'x': ((5, 4), 'float32')}
    """
    import zipfile

    out = {}
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with zf.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                else:
                    shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
            out[info.filename[:-4]] = (tuple(int(v) for v in shape), dtype)
    return out


def json_text(field: str, text: str, *, error=InputError, kind: type | None = dict):
    """Parse the JSON ``text`` read from ``field`` (a file, an array), bounded in depth.

    Nesting deeper than :data:`MAX_JSON_DEPTH` is refused before the text is parsed (counted
    outside strings, in one vectorised pass), so no input reaches the parser's recursion limit.

    Parameters
    ----------
    field : str
        What the text is, for the error (e.g. ``"results file 'r/x/results.json'"``).
    text : str
        The JSON text.
    error : type
        Exception class raised, constructed as ``error(field, value, reason)``.
    kind : type or None
        Type the parsed value must have (default a table, ``dict``); None accepts any.

    Returns
    -------
    object
        The parsed value.

    Examples
    --------
    >>> json_text("meta", '{"a": [1, 2]}')
    {'a': [1, 2]}
    >>> json_text("meta", "[" * 100 + "]" * 100)
    Traceback (most recent call last):
    ...
    flexcontrol.errors.InputError: meta must nest JSON at most 32 levels deep (got '100 levels')
    """
    import json
    import re

    bare = re.sub(r'"(?:[^"\\]|\\.)*"', '""', text)  # brackets inside strings do not nest
    steps = np.frombuffer(bare.encode("utf-8", errors="replace"), dtype=np.uint8)
    depth = np.cumsum(np.isin(steps, (ord("["), ord("{"))).astype(np.int64) - np.isin(steps, (ord("]"), ord("}"))))
    deepest = int(depth.max()) if depth.size else 0
    if deepest > MAX_JSON_DEPTH:
        raise error(field, f"{deepest} levels", f"must nest JSON at most {MAX_JSON_DEPTH} levels deep")
    try:
        value = json.loads(text)
    except (ValueError, RecursionError) as err:
        raise error(field, f"{type(err).__name__}: {str(err)[:120]}", "is not valid JSON") from None
    if kind is not None and not isinstance(value, kind):
        raise error(field, type(value).__name__, f"must be a JSON {'table' if kind is dict else kind.__name__}")
    return value
