"""Tower statistics per scene group for each tower generator (column, dropper), and contact sheets.

For every group and generator it draws ``--draws`` towers at their natural rate (tower i is the
first tower of dataset scene i: ``sample_tower(group, scene_rng(seed, group, i), generator)``),
labels each with the pybullet backend exactly as the dataset does (2 s at 1000 Hz, early exit), and
reports: the natural stable rate; mean height and width of the tower (block widths; width is the
extent along x, across the image); levels per tower (distinct block bottom heights); the share of
upright blocks; and, for 3D groups, the share of the unstable towers that fall only in depth: they
stand when the same tower is rerun with motion locked to the image plane
(``PyBulletBackend(planar_lock=True)``). Prints a table and writes bench/results/towers.json.

The labelling is the slow part (20-100 ms per tower): 16 groups x 1000 draws x 2 generators is
hours on one core; ``--draws 100`` takes minutes.

    .venv/bin/python bench/towers.py [--draws 1000] [--groups all] [--generators column,dropper]
    .venv/bin/python bench/towers.py --contact-sheets   # docs/img/towers_{column,dropper}.png
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from goalrl.backends import make_backend
from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.scene import Scene
from goalrl.towers.jobs import CAMERAS, DEFAULT_CAMERA
from goalrl.towers.sampling import BLOCK_SIZE, GENERATORS, SCENE_GROUPS, sample_tower, scene_rng

OUT = Path(__file__).parent / "results" / "towers.json"
IMG = Path(__file__).parent.parent / "docs" / "img"
UNIT = BLOCK_SIZE[1]  # m: one block width
SHEET_SIZE = 224  # px: contact-sheet renders


def shape_stats(scene: Scene) -> dict[str, float]:
    """Height and width (block widths), levels and upright share of one tower."""
    lo, hi = scene.bounds()
    upright = [b.size[2] > max(b.size[0], b.size[1]) for b in scene.blocks]
    return {
        "height": float(hi[2] / UNIT),
        "width": float((hi[0] - lo[0]) / UNIT),
        "levels": float(len({round(b.bottom, 6) for b in scene.blocks})),
        "upright": float(np.mean(upright)),
    }


def group_stats(group: str, generator: str, draws: int, seed: int, free: Any, locked: Any) -> dict[str, Any]:
    """The statistics of ``draws`` natural towers of ``group`` from ``generator``."""
    t0 = time.perf_counter()
    shapes, stable, depth_only = [], [], []
    for i in range(draws):
        scene = sample_tower(group, scene_rng(seed, group, i), generator)
        shapes.append(shape_stats(scene))
        stable.append(free.check_stability(scene).stable)
        if not stable[-1] and "3D" in group:
            depth_only.append(locked.check_stability(scene).stable)
    row: dict[str, Any] = {k: round(float(np.mean([s[k] for s in shapes])), 3) for k in shapes[0]}
    row["stable_rate"] = round(float(np.mean(stable)), 3)
    row["depth_only_share"] = round(float(np.mean(depth_only)), 3) if depth_only else None
    row["unstable"] = int(draws - sum(stable))
    row["seconds"] = round(time.perf_counter() - t0, 1)
    return row


def table(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    """A Markdown table: one line per group, the generators side by side."""
    gens = list(results)
    keys = [("stable_rate", "stable"), ("height", "height"), ("width", "width"), ("levels", "levels"),
            ("upright", "upright"), ("depth_only_share", "depth-only")]
    head = "| group | " + " | ".join(f"{label} {g}" for _, label in keys for g in gens) + " |"
    lines = [head, "|" + "---|" * (1 + len(keys) * len(gens))]
    for group in results[gens[0]]:
        cells = []
        for key, _ in keys:
            for g in gens:
                v = results[g][group][key]
                cells.append("-" if v is None else f"{v:.2f}")
        lines.append(f"| {group} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def statistics(groups: list[str], generators: list[str], draws: int, seed: int) -> dict[str, Any]:
    free, locked = make_backend("pybullet"), make_backend("pybullet", planar_lock=True)
    try:
        results = {g: {} for g in generators}  # type: dict[str, dict[str, dict[str, Any]]]
        for group in groups:
            for gen in generators:
                results[gen][group] = row = group_stats(group, gen, draws, seed, free, locked)
                print(f"{group:14s} {gen:8s} {row}", flush=True)
    finally:
        free.close()
        locked.close()
    return {"draws": draws, "seed": seed, "results": results}


def contact_sheets(generators: list[str], camera: str = DEFAULT_CAMERA) -> list[Path]:
    """docs/img/towers_<generator>[_<camera>].png (no suffix: the default camera): the first natural
    tower of every group, rendered and labelled."""
    from goalrl.towers.contact_sheet import contact_sheet
    from goalrl.towers.writer import GenerateConfig, generate

    out = []
    suffix = "" if camera == DEFAULT_CAMERA else f"_{camera}"
    with tempfile.TemporaryDirectory(prefix="goalrl-towers-") as tmp:
        for gen in generators:
            config = GenerateConfig(groups=SCENE_GROUPS, per_group=1, generator=gen,
                                    natural_rate=True, image_size=SHEET_SIZE, camera=camera)
            generate(Path(tmp) / gen, config, workers=1, progress=False)
            out.append(contact_sheet(Path(tmp) / gen, IMG / f"towers_{gen}{suffix}.png",
                                     n=len(SCENE_GROUPS)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--draws", type=int, default=1000, help="natural towers per group and generator")
    ap.add_argument("--groups", default="all", help="comma-separated scene groups (default: all)")
    ap.add_argument("--generators", default=",".join(GENERATORS.names()))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--contact-sheets", action="store_true", help="write docs/img/towers_*.png only")
    ap.add_argument("--camera", default=DEFAULT_CAMERA, choices=CAMERAS.names(),
                    help="the contact sheets' camera (default: the datasets' default)")
    args = ap.parse_args(argv)
    generators = [GENERATORS.check(g) for g in args.generators.split(",")]
    if args.contact_sheets:
        for path in contact_sheets(generators, args.camera):
            print(path)
        return 0
    groups = list(SCENE_GROUPS) if args.groups == "all" else args.groups.split(",")
    start = time.perf_counter()
    report = statistics(groups, generators, args.draws, args.seed)
    report.update(provenance=provenance(cells=False), wall_time_s=round(time.perf_counter() - start, 1))
    print(table(report["results"]))
    atomic_write_text(OUT, json.dumps(report, indent=1, sort_keys=True) + "\n")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
