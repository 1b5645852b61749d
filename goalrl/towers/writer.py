"""Write tower datasets: parallel (process pool or Ray), resumable, byte-for-byte deterministic.

The layout on disk (folders, file names, index) belongs to ``goalrl.towers.layout``; the index
rows are sorted by (group order, index).

Resuming: every file is written to a temporary name and renamed; a scene counts as finished once
its record parses and its three images decode, and its record is written after its images.
Starting again with the same command removes leftover temporaries, skips finished scenes, builds
broken ones (a truncated PNG, a torn record) again and rebuilds metadata.jsonl from the records,
so a run killed at any moment (kill -9 included) completes with no duplicate or corrupt row.
One ``generate`` at a time per folder: it holds an exclusive ``flock`` on the folder itself
(released when the process ends, killed or not); a second one is refused, writing nothing. Readers: ``goalrl.towers.layout`` (index, splits, image files, ``load_image``) and
``goalrl.vision.data.load_split`` (a split as tensors).
"""

from __future__ import annotations

import json
import os
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from goalrl import __version__
from goalrl.core.folders import folder_lock as core_folder_lock
from goalrl.core.io import atomic_write_bytes, atomic_write_text
from goalrl.core.parallel import EXECUTORS
from goalrl.towers import layout, provenance
from goalrl.towers.executors import Job, run_jobs
from goalrl.towers.jobs import GenerateConfig, SceneOutput, designated_label, scene_id

SPLIT_STREAM = 2**32 - 1  # third entropy word of the split generator (scene indices stay below)
MAX_PER_GROUP = 1_000_000
MAX_SECONDS = 600.0  # simulated seconds per stability check (the paper: 2)
MAX_HZ = 100_000  # simulation rate (the paper: 1000)
MAX_ATTEMPTS_LIMIT = 1_000_000  # towers sampled per scene at most (default 500)

__all__ = ["GenerateConfig", "GenerateReport", "generate", "index_finished", "split_of"]


@dataclass(frozen=True)
class GenerateReport:
    """What a ``generate`` call did: scenes built now, scenes found finished, per-stage seconds."""

    root: Path
    built: int
    resumed: int
    timings: dict[str, float]
    summary: dict[str, Any]


def split_of(config: GenerateConfig, group: str) -> list[str]:
    """"train" / "test" for every index of ``group``: a fixed 50/50 split drawn from the seed.

    Balanced datasets split the stable-designated and the unstable-designated indices separately,
    so both splits are balanced too. Odd counts give the extra scene to "test".
    """
    rng = np.random.default_rng([config.seed, zlib.crc32(group.encode()), SPLIT_STREAM])
    splits = ["test"] * config.per_group
    strata: dict[bool | None, list[int]] = {}
    for i in range(config.per_group):
        strata.setdefault(designated_label(config, i), []).append(i)
    for key in sorted(strata, key=str):
        members = rng.permutation(strata[key])
        for i in members[: len(members) // 2]:
            splits[int(i)] = "train"
    return splits


def plan(config: GenerateConfig) -> list[Job]:
    """Every scene of the dataset as (group, index, split), in file order."""
    return [
        (group, i, split)
        for group in config.groups
        for i, split in enumerate(split_of(config, group))
    ]


def generate(
    out: str | os.PathLike[str],
    config: GenerateConfig,
    workers: int | None = None,
    executor: str = "local",
    progress: bool = True,
) -> GenerateReport:
    """Generate (or resume) the dataset ``config`` describes in folder ``out``.

    ``workers`` defaults to all cores. Raises ValueError, writing nothing, on bad input or when
    ``out`` holds anything but a dataset of this very configuration. Scenes are built index-major
    (index 0 of every group, then index 1, ...), so a stopped run made usable with
    ``index_finished`` has every group about equally far and balanced.
    """
    workers = _check_run(config, workers, executor)
    root = Path(out)
    with folder_lock(root):
        provenance.prepare_folder(root, config)
        jobs = plan(config)
        todo = [job for job in jobs if not _finished(root, scene_id(job[0], job[1]))]
        todo.sort(key=lambda job: job[1])  # index-major: every group grows evenly (stable sort)
        timings = _run(root, config, todo, workers, executor, progress, resumed=len(jobs) - len(todo))
        summary = _finalize(root, config, jobs)
    return GenerateReport(root, len(todo), len(jobs) - len(todo), timings, summary)


@contextmanager
def folder_lock(root: Path) -> Iterator[None]:
    """Hold an exclusive flock on folder ``root`` (``goalrl.core.folders.folder_lock``: created if
    absent and removed again when a refusal leaves it empty; no lock file is left).

    ValueError naming the folder when another process holds it. The lock goes with the process
    (exit or kill); spawned workers do not inherit it.
    """
    busy = (f"{root} is being written by another `goalrl data generate` (it holds the folder's "
            "lock); wait for it to finish, then rerun to resume")
    with core_folder_lock(root, busy):
        yield


def validate_config(config: GenerateConfig) -> None:
    """Raise ValueError naming the first bad field of ``config``."""
    from goalrl.towers.render import check_image_size
    from goalrl.towers.sampling import parse_group

    if not config.groups:
        raise ValueError("no scene groups given")
    for group in config.groups:
        parse_group(group)
    if len(set(config.groups)) != len(config.groups):
        raise ValueError(f"scene groups repeat: {', '.join(config.groups)}")
    _check_positive("per-group count", config.per_group, MAX_PER_GROUP)
    check_image_size(config.image_size)
    _check_backend(config)
    if isinstance(config.seed, bool) or not isinstance(config.seed, int) or config.seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {config.seed!r}")
    seconds = config.seconds
    if isinstance(seconds, bool) or not isinstance(seconds, int | float) or not (
        0 < seconds <= MAX_SECONDS
    ):  # NaN fails the comparison too
        raise ValueError(f"--seconds must be a number in (0, {MAX_SECONDS}], got {seconds!r}")
    _check_positive("--hz", config.hz, MAX_HZ)
    _check_positive("--max-attempts", config.max_attempts, MAX_ATTEMPTS_LIMIT)


def _check_run(config: GenerateConfig, workers: int | None, executor: str) -> int:
    validate_config(config)
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; choose local or ray")
    workers = (os.cpu_count() or 1) if workers is None else workers
    _check_positive("workers", workers, 4096)
    return workers


def _check_positive(what: str, value: Any, most: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= most:
        raise ValueError(f"{what} must be a positive integer (at most {most}), got {value!r}")


def _check_backend(config: GenerateConfig) -> None:
    from goalrl.backends import BACKENDS

    factory = BACKENDS.get(config.backend)
    if not getattr(factory, "simulates", True):
        raise ValueError(f"backend {config.backend!r} does not simulate motion, so it gives no "
                         "after-simulation frame; use a simulating one such as pybullet or pymunk")
    flat = [g for g in config.groups if "-3D-" in g]
    if getattr(factory, "planar", False) and flat:
        raise ValueError(f"the {config.backend} backend is 2D only; 3D groups need a 3D one "
                         f"such as pybullet: {', '.join(flat)}")


def _finished(root: Path, sid: str) -> bool:
    """The scene's record parses (a row of this scene) and its three PNGs decode."""
    pngs = {d: layout.png_path(root, d, sid) for d in layout.IMAGE_FOLDERS}
    if not layout.record_path(root, sid).is_file() or not all(f.is_file() for f in pngs.values()):
        return False
    try:
        row = layout.read_record(root, sid)
        for folder, png in pngs.items():
            layout.load_image(png, None, mask=folder == layout.MASKS)
    except ValueError:  # a torn record (JSONDecodeError), a truncated or foreign PNG
        return False
    return isinstance(row, dict) and row.get("id") == sid


def _run(
    root: Path, config: GenerateConfig, todo: list[Job], workers: int, executor: str,
    progress: bool, resumed: int,
) -> dict[str, float]:
    from tqdm import tqdm

    totals: dict[str, float] = {}
    bar = tqdm(total=len(todo) + resumed, initial=resumed, unit="scene", disable=not progress)
    with bar:
        for output in run_jobs(config, todo, workers, executor):
            output.timings["write"] = _write_scene(root, output)
            for stage, seconds in output.timings.items():
                totals[stage] = totals.get(stage, 0.0) + seconds
            bar.update(1)
    return totals


def _write_scene(root: Path, output: SceneOutput) -> float:
    """Images first, record last (the record marks the scene finished); returns seconds taken."""
    import time

    t0 = time.perf_counter()
    sid = output.row["id"]
    atomic_write_bytes(layout.png_path(root, layout.IMAGES, sid), output.image_png)
    atomic_write_bytes(layout.png_path(root, layout.MASKS, sid), output.mask_png)
    atomic_write_bytes(layout.png_path(root, layout.AFTER, sid), output.after_png)
    atomic_write_text(layout.record_path(root, sid), layout.dumps(output.row))
    return time.perf_counter() - t0


def index_finished(out: str | os.PathLike[str]) -> int:
    """Write images/metadata.jsonl from the scenes finished so far (a stopped run); return rows.

    The next ``generate`` with the same configuration completes the dataset as usual.
    """
    root = Path(out)
    config = layout.config_from(layout.read_metadata(root))
    done = [j for j in plan(config) if _finished(root, scene_id(j[0], j[1]))]
    rows = [layout.read_record(root, scene_id(g, i)) for g, i, _ in done]
    layout.write_index(root, rows)
    return len(rows)


def _finalize(root: Path, config: GenerateConfig, jobs: list[Job]) -> dict[str, Any]:
    """Rebuild images/metadata.jsonl from the records (file order) and write summary.json."""
    rows = [layout.read_record(root, scene_id(g, i)) for g, i, _ in jobs]
    layout.write_index(root, rows)
    summary = provenance.summarize(config, rows, __version__)
    atomic_write_text(root / layout.SUMMARY_NAME, json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return summary

