"""Several studies at once: the studies that do not sweep cases run side by side.

``flexcontrol study all`` runs every study. A study that sweeps cases (``SWEEPS = True`` in its
module: the robustness Monte Carlo, the identification fits, the model validation's arms) already
spreads its cases over the pool's workers (at full size; its quick variant is small and runs as a
single study); a study that times controllers against their sample
period (``TIMED = True``: the controller comparison, the tip tracking) must have the machine to
itself, or its real-time verdicts would measure the other studies' load. The others are single
computations. With the local executor and more than one worker, :func:`run_studies` first runs
those single studies in a pool of worker processes, one study per worker at a time (longest first,
by ``COST``, or ``QUICK_COST`` for the quick variants, so that the workers finish together), then the others one after another in this
process. Every study
writes the same files as alone (its results do not depend on the process it runs in); the
callback ``on_done`` sees each result as it completes.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import time
from pathlib import Path
from typing import Callable

__all__ = ["run_studies", "alone"]


def alone(study, quick: bool = False) -> bool:
    """True if ``study`` (a registered :class:`~flexcontrol.studies.framework.Study`) runs on its
    own: it times controllers, or (``quick=False``) it sweeps cases over the pool itself. The
    quick variants of the sweeps are a few dozen cases: they run side by side with the single
    studies, each in one worker with the serial executor (the same results: every case carries
    its own seed)."""
    mod = study.load()
    return bool(getattr(mod, "TIMED", False) or (not quick and getattr(mod, "SWEEPS", False)))


def _cost(study, quick: bool) -> float:
    mod = study.load()
    return float(getattr(mod, "QUICK_COST", getattr(mod, "COST", 1.0)) if quick else getattr(mod, "COST", 1.0))


def _init(ppid: int, messages: bool) -> None:
    import logging
    import sys

    from flexcontrol.model.native import LOGGER
    from flexcontrol.studies.executors import _watch_parent

    _watch_parent(ppid)
    if messages:      # the worker's compilations, as the command prints its own
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(message)s"))
        LOGGER.addHandler(handler)
        LOGGER.setLevel(logging.INFO)


def _one(name: str, params: dict, model: str, out_dir: str, quick: bool) -> tuple:
    """Run study ``name`` in this worker (plain data in and out)."""
    from flexcontrol.model.arm import Arm
    from flexcontrol.model.parameters import ArmParameters
    from flexcontrol.studies.framework import run_study

    started = time.perf_counter()
    res = run_study(name, Arm(ArmParameters.from_dict(params), model=model), out_dir, quick=quick, executor="serial")
    return name, res.status, bool(res.success), res.message, time.perf_counter() - started


def run_studies(names: list[str], arm, out_dir, *, quick: bool, workers: int, on_done: Callable,
                run_one: Callable, messages: bool = True, around: Callable = contextlib.nullcontext) -> None:
    """Run studies ``names``: the single ones side by side in ``workers`` processes, then the
    others (:func:`alone`) through ``run_one(name) -> (status, success, message)`` in this process.

    ``on_done(name, status, success, message, wall_s)`` is called as each study ends;
    ``around(label)`` is a context manager around the side-by-side phase (a heartbeat).
    """
    from flexcontrol.studies.framework import STUDIES

    single = [n for n in names if n in STUDIES and not alone(STUDIES[n], quick)
              and STUDIES[n].module.startswith("flexcontrol.studies.builtin.")]
    single.sort(key=lambda n: -_cost(STUDIES[n], quick))
    rest = [n for n in names if n not in single]
    if single and workers > 1:
        ctx = multiprocessing.get_context("spawn")
        params, model = arm.parameters.to_dict(), arm.model
        with around(f"studies {', '.join(single)}"), \
                cf.ProcessPoolExecutor(max_workers=min(workers, len(single)), mp_context=ctx, initializer=_init,
                                       initargs=(os.getpid(), messages)) as pool:
            futs = [pool.submit(_one, n, params, model, str(Path(out_dir)), quick) for n in single]
            for f in cf.as_completed(futs):
                on_done(*f.result())
    else:
        rest = names
    for name in rest:
        started = time.perf_counter()
        status, success, message = run_one(name)
        on_done(name, status, success, message, time.perf_counter() - started)
