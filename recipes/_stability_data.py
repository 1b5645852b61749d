"""The stability recipes' dataset: ``goalrl.vision.dataset.generate`` when importable, else a fallback.

The fallback drives the very same per-scene function (``goalrl.vision.scene_job.generate_scene``,
a pure function of config, group and index) in a process pool, interleaving groups so every group
grows evenly, and writes the DESIGN.md layout (images/, masks/, after/, images/metadata.jsonl,
metadata.json) with the writer's fixed stratified 50/50 split (same rule as ``dataset.split_of``).
It exists because the recipes had to start before the writer was importable; ``rebuild_index``
turns a partly generated folder into a usable (smaller) dataset.

    python recipes/_stability_data.py OUT --per-group N --image-size PX --seed S --workers W
"""

from __future__ import annotations

import argparse
import json
import sys
import zlib
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from goalrl import __version__
from goalrl.scene import atomic_write_bytes, atomic_write_text
from goalrl.vision.towers import SCENE_GROUPS

SPLIT_STREAM = 2**32 - 1  # as goalrl.vision.dataset: third entropy word of the split generator


def split_of(config, group: str) -> list[str]:
    """The writer's split: stable- and unstable-designated indices halved separately, seeded."""
    from goalrl.vision.scene_job import designated_label

    rng = np.random.default_rng([config.seed, zlib.crc32(group.encode()), SPLIT_STREAM])
    splits = ["test"] * config.per_group
    strata: dict = {}
    for i in range(config.per_group):
        strata.setdefault(designated_label(config, i), []).append(i)
    for key in sorted(strata, key=str):
        members = rng.permutation(strata[key])
        for i in members[: len(members) // 2]:
            splits[int(i)] = "train"
    return splits


def _job(args: tuple) -> str:
    from goalrl.vision.scene_job import generate_scene

    root, config, group, index, split = args
    out = generate_scene(config, group, index, split)
    sid = out.row["id"]
    atomic_write_bytes(root / "images" / f"{sid}.png", out.image_png)
    atomic_write_bytes(root / "masks" / f"{sid}.png", out.mask_png)
    atomic_write_bytes(root / "after" / f"{sid}.png", out.after_png)
    atomic_write_text(root / "records" / f"{sid}.json", json.dumps(out.row, sort_keys=True))
    return sid


def fallback_generate(
    root: Path, per_group: int, image_size: int, seed: int, workers: int,
    groups: tuple[str, ...] = SCENE_GROUPS, progress: bool = True,
) -> None:
    """Generate every scene not yet recorded under ``root``, then write the index."""
    from tqdm import tqdm

    from goalrl.vision.scene_job import GenerateConfig, scene_id

    config = GenerateConfig(groups=groups, per_group=per_group, image_size=image_size, seed=seed)
    for folder in ("images", "masks", "after", "records"):
        (root / folder).mkdir(parents=True, exist_ok=True)
    splits = {g: split_of(config, g) for g in groups}
    jobs = [(root, config, g, i, splits[g][i]) for i in range(per_group) for g in groups
            if not (root / "records" / f"{scene_id(g, i)}.json").is_file()]
    if not (root / "metadata.json").is_file():  # keep the writer's own, if it started this folder
        atomic_write_text(root / "metadata.json", json.dumps(
            {"config": config.to_dict(), "seed": seed, "goalrl_version": __version__,
             "writer": "recipes/_stability_data.py fallback (goalrl.vision.scene_job)"}, indent=2))
    if workers == 1:
        for job in tqdm(jobs, unit="scene", disable=not progress):
            _job(job)
    else:
        with get_context("spawn").Pool(workers) as pool:
            done = pool.imap_unordered(_job, jobs)
            for _ in tqdm(done, total=len(jobs), unit="scene", disable=not progress):
                pass
    rebuild_index(root)


def rebuild_index(root: Path, max_index: int | None = None) -> int:
    """Write images/metadata.jsonl from the finished records (group order, then index).

    ``max_index``: keep only scenes with index < max_index (the same first scenes of every group).
    """
    rows = [json.loads(p.read_text()) for p in (root / "records").glob("*.json")]
    if max_index is not None:
        rows = [r for r in rows if r["index"] < max_index]
    order = {g: k for k, g in enumerate(SCENE_GROUPS)}
    rows.sort(key=lambda r: (order[r["group"]], r["index"]))
    text = "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows)
    atomic_write_text(root / "images" / "metadata.jsonl", text)
    return len(rows)


def generate_dataset(
    root: Path, per_group: int, image_size: int, seed: int, workers: int,
    groups: tuple[str, ...] = SCENE_GROUPS, progress: bool = True, interleave: bool = False,
) -> None:
    """The team's writer if it imports (and ``interleave`` is off), else the fallback above."""
    try:
        from goalrl.vision.dataset import GenerateConfig, generate
    except ImportError:
        fallback_generate(root, per_group, image_size, seed, workers, groups, progress)
        return
    if interleave or ((root / "records").is_dir() and not (root / "summary.json").is_file()):
        # Interleaved order (every group grows evenly, so a stopped run is still usable), or a
        # folder the fallback started: the fallback finishes it with the same scenes and split.
        fallback_generate(root, per_group, image_size, seed, workers, groups, progress)
        return
    config = GenerateConfig(groups=groups, per_group=per_group, image_size=image_size, seed=seed)
    generate(root, config, workers=workers, progress=progress)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path)
    p.add_argument("--per-group", type=int, required=True)
    p.add_argument("--image-size", type=int, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--rebuild-index", action="store_true", help="only rebuild metadata.jsonl")
    p.add_argument("--max-index", type=int, default=None, help="with --rebuild-index: first N/group")
    p.add_argument("--interleave", action="store_true", help="grow every group evenly (fallback)")
    a = p.parse_args()
    if a.rebuild_index:
        print(f"{rebuild_index(a.out, a.max_index)} rows")
        return 0
    generate_dataset(a.out, a.per_group, a.image_size, a.seed, a.workers, interleave=a.interleave)
    return 0


if __name__ == "__main__":
    sys.exit(main())
