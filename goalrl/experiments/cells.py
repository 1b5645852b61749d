"""Run a recipe's cells: in this process, in a local process pool, or as Ray tasks.

A cell is one unit of a recipe's sweep (a seed x variant x group): a picklable spec handed to a
top-level function. Cells are seeded and deterministic, so the executor changes only where they
run, never what they return; results come back in cell order. A cell whose result is already on
disk (``finished(spec)`` returns it) is not run again.

    results = run_cells(train_cell, specs, workers=2, executor="local", finished=finished_cell)

``executor="local"`` with ``workers=1`` runs the cells one after another in this process; more
workers start a ``spawn`` process pool. ``executor="ray"`` runs each cell as a Ray task: on the
cluster at ``RAY_ADDRESS`` when set, else on a local Ray with ``workers`` CPUs (as the dataset
generator does, ``goalrl.core.parallel``). Workers use one torch thread each.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from goalrl.core.parallel import EXECUTORS, exit_with_parent, init_ray
from goalrl.core.threads import set_threads

S = TypeVar("S")
R = TypeVar("R")

__all__ = ["EXECUTORS", "run_cells"]


def run_cells(
    fn: Callable[[S], R], specs: Sequence[S], *, workers: int = 1, executor: str = "local",
    finished: Callable[[S], R | None] | None = None,
) -> list[R]:
    """``[fn(spec) for spec in specs]``, run by ``executor`` on ``workers``; finished cells reused."""
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; choose {' or '.join(EXECUTORS)}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    done = [finished(s) if finished is not None else None for s in specs]
    todo = [s for s, r in zip(specs, done, strict=True) if r is None]
    fresh = iter(_execute(fn, todo, workers, executor) if todo else [])
    return [next(fresh) if r is None else r for r in done]


def _execute(fn: Callable[[S], R], specs: list[S], workers: int, executor: str) -> list[R]:
    if executor == "ray":
        return _run_ray(fn, specs, workers)
    if workers == 1 or len(specs) == 1:
        return [fn(s) for s in specs]
    return _run_pool(fn, specs, min(workers, len(specs)))


def _run_pool(fn: Callable[[S], R], specs: list[S], workers: int) -> list[R]:
    # spawn: workers start clean (no inherited engine clients, torch threads or locks).
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(workers, ctx, initializer=_start_worker,
                             initargs=(os.getpid(),)) as pool:
        return list(pool.map(fn, specs))


def _start_worker(parent: int) -> None:
    """Pool initializer: one torch thread; exit when the driver dies."""
    _one_thread()
    exit_with_parent(parent)


def _run_ray(fn: Callable[[S], R], specs: list[S], workers: int) -> list[R]:
    import ray

    started = init_ray(ray, workers)
    try:
        task = ray.remote(num_cpus=1)(_ray_cell)
        return list(ray.get([task.remote(fn, s) for s in specs]))
    finally:
        if started:
            ray.shutdown()


def _ray_cell(fn: Callable[[Any], Any], spec: Any) -> Any:
    _one_thread()
    return fn(spec)


def _one_thread() -> None:
    set_threads(1)
