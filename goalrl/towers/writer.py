"""Write tower datasets: parallel (process pool or Ray), resumable, byte-for-byte deterministic.

Layout (DESIGN.md, "Dataset on disk"; docs/dataset.md has the full schema)::

    DIR/metadata.json          schema version, generator config, seed, label definition, version
    DIR/images/<id>.png        RGB before simulation
    DIR/masks/<id>.png         foreground mask (255 on blocks)
    DIR/after/<id>.png         frame after simulation, same camera
    DIR/images/metadata.jsonl  one row per scene, sorted by (group order, index)
    DIR/records/<id>.json      the row of each finished scene (what resuming reads)
    DIR/summary.json           per group: scenes, stable count, natural stable rate, attempts

Resuming: every file is written to a temporary name and renamed; a scene counts as finished once
its record exists, and its record is written after its three images. Starting again with the same
command removes leftover temporaries, skips finished scenes and rebuilds metadata.jsonl from the
records, so a run killed at any moment (kill -9 included) completes with no duplicate or corrupt
row. The torch reader is ``goalrl.vision.tower_dataset.TowerDataset`` (re-exported here).
"""

from __future__ import annotations

import json
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from goalrl import __version__
from goalrl.core.io import atomic_write_bytes, atomic_write_text
from goalrl.towers import layout as dataset_meta
from goalrl.towers.executors import EXECUTORS, Job, run_jobs
from goalrl.towers.jobs import GenerateConfig, SceneOutput, designated_label, scene_id

if TYPE_CHECKING:
    from goalrl.vision.tower_dataset import TowerDataset

SPLIT_STREAM = 2**32 - 1  # third entropy word of the split generator (scene indices stay below)
MAX_PER_GROUP = 1_000_000
FOLDERS = ("images", "masks", "after", "records")

__all__ = [
    "GenerateConfig", "GenerateReport", "generate", "index_finished", "split_of", "TowerDataset",
]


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
    dataset_meta.prepare_folder(root, config)
    jobs = plan(config)
    todo = [job for job in jobs if not _finished(root, scene_id(job[0], job[1]))]
    todo.sort(key=lambda job: job[1])  # index-major: every group grows evenly (stable sort)
    timings = _run(root, config, todo, workers, executor, progress, resumed=len(jobs) - len(todo))
    summary = _finalize(root, config, jobs)
    return GenerateReport(root, len(todo), len(jobs) - len(todo), timings, summary)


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
    if config.backend not in ("pybullet", "pymunk"):
        raise ValueError(f"unknown backend {config.backend!r}; choose pybullet or pymunk")
    flat = [g for g in config.groups if "-3D-" in g]
    if config.backend == "pymunk" and flat:
        raise ValueError(f"the pymunk backend is 2D only; 3D groups need pybullet: {', '.join(flat)}")


def _finished(root: Path, sid: str) -> bool:
    files = [root / "records" / f"{sid}.json"] + [root / d / f"{sid}.png" for d in FOLDERS[:3]]
    return all(f.is_file() for f in files)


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
    atomic_write_bytes(root / "images" / f"{sid}.png", output.image_png)
    atomic_write_bytes(root / "masks" / f"{sid}.png", output.mask_png)
    atomic_write_bytes(root / "after" / f"{sid}.png", output.after_png)
    atomic_write_text(root / "records" / f"{sid}.json", dataset_meta.dumps(output.row))
    return time.perf_counter() - t0


def index_finished(out: str | os.PathLike[str]) -> int:
    """Write images/metadata.jsonl from the scenes finished so far (a stopped run); return rows.

    The next ``generate`` with the same configuration completes the dataset as usual.
    """
    root = Path(out)
    meta_path = root / dataset_meta.METADATA_NAME
    if not meta_path.is_file():
        raise FileNotFoundError(f"no tower dataset at {root}: {meta_path} is missing")
    config = dataset_meta.config_from(json.loads(meta_path.read_text()))
    done = [j for j in plan(config) if _finished(root, scene_id(j[0], j[1]))]
    rows = [json.loads((root / "records" / f"{scene_id(g, i)}.json").read_text()) for g, i, _ in done]
    atomic_write_text(root / "images" / "metadata.jsonl", "".join(dataset_meta.dumps(r) + "\n" for r in rows))
    return len(rows)


def _finalize(root: Path, config: GenerateConfig, jobs: list[Job]) -> dict[str, Any]:
    """Rebuild images/metadata.jsonl from the records (file order) and write summary.json."""
    rows = [
        json.loads((root / "records" / f"{scene_id(g, i)}.json").read_text()) for g, i, _ in jobs
    ]
    atomic_write_text(root / "images" / "metadata.jsonl", "".join(dataset_meta.dumps(r) + "\n" for r in rows))
    summary = dataset_meta.summarize(config, rows, __version__)
    atomic_write_text(root / "summary.json", json.dumps(summary, indent=2, sort_keys=True) + "\n")
    return summary


def __getattr__(name: str) -> Any:
    # The torch reader is imported lazily: writing a dataset does not need torch.
    if name == "TowerDataset":
        from goalrl.vision.tower_dataset import TowerDataset

        return TowerDataset
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
