"""Sweep executors of :func:`flexcontrol.studies.framework.run_cases`: serial, a local process pool, Dask.

Each executor is ``executor(fn, pending, scheduler, on_done)``: it evaluates ``fn(case)`` for the
``(index, case)`` pairs in ``pending`` and calls ``on_done(index, result)`` in this process as each
finishes. The local pool's workers end as soon as their parent is gone (a watchdog thread) and are
killed on SIGTERM; on Ctrl-C the cases still running are finished and kept, then the interrupt
propagates.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextvars
import math
import multiprocessing
import os
import time
from typing import Callable

from flexcontrol.errors import InputError

__all__ = ["EXECUTORS", "check_executor", "check_workers", "default_workers", "WORKERS"]

#: Processes of the local pool and workers of the built-in Dask cluster (None: :func:`default_workers`),
#: set by :func:`flexcontrol.studies.framework.run_study` / ``run_cases`` for the duration of a sweep.
WORKERS: contextvars.ContextVar[int | None] = contextvars.ContextVar("flexcontrol_sweep_workers", default=None)


def default_workers() -> int:
    """The cores this process may run on (its CPU affinity where the platform has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - platforms without sched_getaffinity
        return max(1, os.cpu_count() or 1)


def check_workers(workers) -> int | None:
    """``workers`` as a positive int (None stays None), or :class:`InputError`."""
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, (int, float)) or not math.isfinite(workers) \
            or workers != int(workers) or workers < 1:
        raise InputError("workers", workers, "must be a whole number of processes >= 1")
    return int(workers)


def _n_workers(pending) -> int:
    return max(1, min(WORKERS.get() or default_workers(), len(pending)))


def _serial(fn, pending, scheduler, on_done):
    for i, case in pending:
        on_done(i, fn(case))


#: User study files loaded in this process (module name -> file path): a worker imports them
#: before it unpickles a case function defined in one (:func:`flexcontrol.studies.framework.load_study_file`).
USER_MODULES: dict[str, str] = {}


def import_user_modules(modules: dict) -> None:
    """Import each user study file of ``modules`` (name -> path) under its module name, unless
    already imported (a pool worker's initializer; on Dask, run on every worker)."""
    import importlib.util
    import sys

    for name, path in modules.items():
        if name in sys.modules:
            continue
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)


def _user_modules_of(fn) -> dict:
    """The user study module ``fn`` is defined in (name -> path), if any: the only one its
    workers need (another study file of the process may be gone by now)."""
    name = getattr(fn, "__module__", None)
    return {name: USER_MODULES[name]} if name in USER_MODULES else {}


def _init_worker(ppid: int, modules: dict) -> None:
    """Pool worker initializer: the parent watchdog, then the user's study modules."""
    _watch_parent(ppid)
    import_user_modules(modules)


def _watch_parent(ppid: int, period: float = 0.5) -> None:
    """Worker initializer: end this worker as soon as its parent is gone (killed or crashed)."""
    import os
    import threading

    def watch():
        while True:
            if os.getppid() != ppid:
                os._exit(1)
            time.sleep(period)

    threading.Thread(target=watch, name="flexcontrol-parent-watchdog", daemon=True).start()


def _kill_workers(pool) -> None:
    for proc in list(getattr(pool, "_processes", {}).values()):
        if proc.is_alive():
            proc.kill()


def _local(fn, pending, scheduler, on_done):
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=_n_workers(pending), mp_context=ctx, initializer=_init_worker,
                                initargs=(os.getpid(), _user_modules_of(fn))) as pool:
        futs = {pool.submit(fn, case): i for i, case in pending}
        recorded = set()
        try:
            for f in cf.as_completed(futs):
                on_done(futs[f], f.result())
                recorded.add(f)
        except SystemExit:  # SIGTERM: end every worker now, keep what is on disk (no cancel first: the pool's
            _kill_workers(pool)  # manager thread would print an InvalidStateError traceback, CPython gh-107219)
            raise
        except BaseException:
            for f in futs:
                f.cancel()
            # keep what the running workers still finish, then re-raise
            for f in futs:
                if f in recorded or f.cancelled():
                    continue
                try:
                    res = f.result()
                except BaseException:
                    continue
                on_done(futs[f], res)
            raise


def _dask(fn, pending, scheduler, on_done):
    from dask.distributed import Client, as_completed

    # the built-in cluster listens on loopback only and opens no dashboard
    client = Client(scheduler) if scheduler else Client(processes=True, n_workers=_n_workers(pending), threads_per_worker=1,
                                                        host="127.0.0.1", dashboard_address=None)
    try:
        modules = _user_modules_of(fn)
        if modules:  # the file must exist at the same path on a real cluster's workers
            client.run(import_user_modules, modules)
        futs = {client.submit(fn, case, pure=False): i for i, case in pending}
        recorded = set()
        try:
            for f in as_completed(list(futs)):
                on_done(futs[f], f.result())
                recorded.add(f)
        except BaseException:
            # keep every case that did finish, so that a rerun resumes after it
            for f in futs:
                if f not in recorded and f.status == "finished":
                    on_done(futs[f], f.result())
            raise
    finally:
        client.close()


#: Sweep executors by name.
EXECUTORS: dict[str, Callable] = {"local": _local, "dask": _dask, "serial": _serial}

def check_executor(executor: str, scheduler: str | None = None) -> None:
    """Raise :class:`InputError` if ``executor`` is unknown or cannot be used here."""
    if executor not in EXECUTORS:
        raise InputError("executor", executor, f"is not an executor (known: {', '.join(EXECUTORS)})")
    if scheduler is not None and executor != "dask":
        raise InputError("scheduler", scheduler, "is only used with executor 'dask' (--executor dask)")
    if executor == "dask":
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise InputError("executor", "dask", "needs dask.distributed, which is not installed "
                             "(pip install 'dask[distributed]'), or use --executor local") from None


