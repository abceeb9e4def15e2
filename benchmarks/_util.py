"""Small helpers shared by the benchmark scripts: timing, tables, machine description."""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import statistics
import sys
import time
import timeit
from importlib.metadata import PackageNotFoundError, version

import numpy as np


def pkg_version(name: str) -> str:
    try:
        return version(name)
    except PackageNotFoundError:
        return "not installed"


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_average() -> float | None:
    try:
        return os.getloadavg()[0]
    except (OSError, AttributeError):
        return None


class CpuMonitor:
    """CPU time used by *other* processes while the benchmark runs (Linux ``/proc/stat``):
    all CPUs' busy time minus this process's (and its finished children's) CPU time."""

    def __init__(self):
        self.start = self._snap()

    @staticmethod
    def _snap():
        try:
            with open("/proc/stat") as fh:
                f = [int(v) for v in fh.readline().split()[1:]]
        except (OSError, ValueError):
            return None
        tick = os.sysconf("SC_CLK_TCK")
        busy = (f[0] + f[1] + f[2] + f[5] + f[6]) / tick  # user nice system irq softirq
        steal = (f[7] if len(f) > 7 else 0) / tick
        t = os.times()
        own = t.user + t.system + t.children_user + t.children_system
        return busy, steal, own, time.monotonic()

    def others(self) -> dict | None:
        """Average CPUs used by other processes (and stolen by the hypervisor) since start."""
        end = self._snap()
        if self.start is None or end is None:
            return None
        dt = end[3] - self.start[3]
        other = max(0.0, (end[0] - self.start[0]) - (end[2] - self.start[2])) / dt
        steal = (end[1] - self.start[1]) / dt
        return {"other_cpus": other, "steal_cpus": steal, "wall_s": dt}


def machine_info() -> dict:
    """What the figures were measured on."""
    from flexcontrol.sim.native import compiler_available

    return {
        "load_average_1min_at_start": load_average(),
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "host_cpu": cpu_model(),
        "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
        "flexcontrol": pkg_version("flexcontrol"),
        "numpy": pkg_version("numpy"),
        "scipy": pkg_version("scipy"),
        "casadi": pkg_version("casadi"),
        "control": pkg_version("control"),
        "c_compiler": compiler_available() or "none (CasADi virtual machine / Python engine)",
    }


def print_header(title: str, info: dict, mode: str) -> None:
    print("=" * 100)
    print(f"{title}  [{mode}]")
    print(f"  {info['date']}  |  {info['host_cpu']}  |  {info['cpus']} CPUs")
    print(f"  python {info['python']}, flexcontrol {info['flexcontrol']}, numpy {info['numpy']}, "
          f"scipy {info['scipy']}, casadi {info['casadi']}, control {info['control']}")
    print(f"  C compiler: {info['c_compiler']}")
    load = info.get("load_average_1min_at_start")
    if load is not None:
        print(f"  load average (1 min) at start: {load:.2f} (lags; the busy check is printed at the end)")
    print("=" * 100)


def print_footer(results: dict, monitor: CpuMonitor | None = None) -> None:
    """How busy the machine was with other work during the run (since ``monitor`` was made, or
    since this module was imported)."""
    o = (monitor or _IMPORT_MONITOR).others()
    results["other_processes"] = o
    if o is None:
        return
    cpus = os.cpu_count() or 1
    print(f"\nother processes used {o['other_cpus']:.2f} of {cpus} CPUs on average during this run "
          f"({o['wall_s']:.0f} s); hypervisor steal {o['steal_cpus']:.2f} CPUs")
    load = o["other_cpus"] + o["steal_cpus"]
    if load > max(cpus - 1.0, 0.0) - 0.1:
        print("WARNING: other work competed for the CPU this run used; the timings are inflated and noisy "
              "-- rerun on an idle machine")
    elif load > 0.1:
        print(f"note: some background load (on average under one of the {cpus} CPUs): single-threaded figures are "
              "probably little affected, but bursts may have inflated individual figures")


def section(title: str) -> None:
    print()
    print(title)
    print("-" * len(title))


def time_call(fn, *, repeat: int = 7, min_time: float = 0.1, number: int | None = None) -> dict:
    """Time ``fn()``: ``repeat`` measurements of ``number`` calls each (chosen so one
    measurement lasts about ``min_time`` s unless given). Returns seconds per call."""
    timer = timeit.Timer(fn)
    if number is None:
        number = 1
        while True:
            t = timer.timeit(number)
            if t >= min_time or number >= 1_000_000:
                break
            number = max(number * 2, int(number * min_time / max(t, 1e-9) * 1.1))
    per_call = [t / number for t in timer.repeat(repeat=repeat, number=number)]
    return {"median": statistics.median(per_call), "min": min(per_call), "number": number, "repeat": repeat}


def wall(fn):
    """Run ``fn()`` once; return (result, seconds)."""
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def fmt_time(s: float | None) -> str:
    """Seconds in a readable unit."""
    if s is None:
        return "-"
    if s < 1e-6:
        return f"{s * 1e9:.0f} ns"
    if s < 1e-3:
        return f"{s * 1e6:.2f} us"
    if s < 1.0:
        return f"{s * 1e3:.1f} ms"
    return f"{s:.2f} s"


def fmt_sci(v: float | None) -> str:
    return "-" if v is None else f"{v:.1e}"


def print_table(headers: list[str], rows: list[list], right: set[int] | None = None) -> None:
    """Plain-text table; columns in ``right`` (default: all but the first) right-aligned."""
    right = set(range(1, len(headers))) if right is None else right
    cells = [[str(c) for c in r] for r in rows]
    width = [max(len(headers[i]), *(len(r[i]) for r in cells)) if cells else len(headers[i])
             for i in range(len(headers))]

    def line(vals):
        return "  ".join(v.rjust(width[i]) if i in right else v.ljust(width[i]) for i, v in enumerate(vals))

    print(line(headers))
    print("  ".join("-" * w for w in width))
    for r in cells:
        print(line(r))


def write_json(path: str | None, payload: dict) -> None:
    if path:
        with open(path, "w") as fh:
            json.dump(payload, fh, indent=2, default=float)
        print(f"\nresults written to {path}")


_IMPORT_MONITOR = CpuMonitor()


def timed(fn, repeat: int) -> dict:
    """One warm-up call, then ``repeat`` timed calls of ``fn() -> Trajectory``."""
    tr, first = wall(fn)
    total, engine = [], []
    for _ in range(repeat):
        tr, t = wall(fn)
        total.append(t)
        engine.append(tr.info["wall_time_s"])
    return {"median": statistics.median(total), "min": min(total), "max": max(total),
            "engine_median": statistics.median(engine), "first_in_process": first, "runs": total, "tr": tr}


def max_err(X, ref_x):
    """Largest abs differences of the coordinates and of the rates of states X from ref_x."""
    n = len(X)
    d = np.abs(X - ref_x[:n])
    nq = X.shape[1] // 2
    return float(np.max(d[:, :nq])), float(np.max(d[:, nq:]))
