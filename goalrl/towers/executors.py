"""Run ``scene_job.generate_scene`` over many scenes: in-process, a process pool, or Ray tasks.

Every executor yields ``SceneOutput`` objects in completion order (the writer does not depend on
order) and keeps at most ``INFLIGHT_PER_WORKER * workers`` scenes in flight, so memory stays flat in
the number of scenes. Ray is imported only when asked for.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from goalrl.core.parallel import exit_with_parent, init_ray
from goalrl.towers.jobs import GenerateConfig, SceneOutput, generate_scene

INFLIGHT_PER_WORKER = 4  # scenes queued per worker: keeps workers busy, memory bounded
Job = tuple[str, int, str]  # (group, index, split)


def run_jobs(
    config: GenerateConfig, jobs: Sequence[Job], workers: int, executor: str
) -> Iterator[SceneOutput]:
    """Yield one SceneOutput per job, using ``workers`` processes of ``executor``."""
    if executor == "ray":
        return _run_ray(config, jobs, workers)
    if workers == 1:
        return (generate_scene(config, *job) for job in jobs)
    return _run_pool(config, jobs, workers)


def _run_pool(config: GenerateConfig, jobs: Sequence[Job], workers: int) -> Iterator[SceneOutput]:
    # spawn: workers start clean (no inherited engine clients or threads from the parent).
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(workers, ctx, initializer=exit_with_parent, initargs=(os.getpid(),)) as pool:
        pending: set[Future[SceneOutput]] = set()
        todo = iter(jobs)
        try:
            while True:
                for job in todo:
                    pending.add(pool.submit(generate_scene, config, *job))
                    if len(pending) >= INFLIGHT_PER_WORKER * workers:
                        break
                if not pending:
                    return
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        finally:
            for fut in pending:
                fut.cancel()


def _run_ray(config: GenerateConfig, jobs: Sequence[Job], workers: int) -> Iterator[SceneOutput]:
    import ray

    started = init_ray(ray, workers)
    try:
        task = ray.remote(num_cpus=1)(generate_scene)
        pending: list[Any] = []
        todo = iter(jobs)
        while True:
            for job in todo:
                pending.append(task.remote(config, *job))
                if len(pending) >= INFLIGHT_PER_WORKER * workers:
                    break
            if not pending:
                return
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        if started:
            ray.shutdown()
