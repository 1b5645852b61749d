"""Benchmark: how a dataset's camera frames its towers, per scene group, from its masks.

For each group of the dataset DATA: the camera's image scale (px per m, from the rows), a block's
short side (1 m) in pixels at the tables' 64 px network input, the median and the smallest larger
side of the foreground mask's bounding box as a fraction of the image side, and how many scenes
have a mask pixel on the image border (a tower cut by the frame). Targets of the group camera
(issue 34): median at least 0.40, no mask on the border. Prints a table, writes
bench/results/framing-<dataset name>.json.

    .venv/bin/python bench/framing.py DATA [DATA ...]
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.towers.layout import image_path, load_image, read_index, read_metadata

NETWORK_INPUT = 64  # px: the stability tables' network input
MEDIAN_TARGET = 0.40  # the group camera's target: median larger mask side / image side


def mask_stats(mask: np.ndarray) -> tuple[float, bool]:
    """(larger side of the mask's bounding box / image side, whether it touches the border)."""
    ys, xs = np.nonzero(mask)
    if not len(ys):
        return 0.0, False
    side = max(ys.max() - ys.min() + 1, xs.max() - xs.min() + 1) / mask.shape[0]
    border = bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())
    return float(side), border


def group_table(data: Path) -> dict[str, dict[str, Any]]:
    """Per group of ``data``: scenes, px per m, block px at the network input, mask sides, border."""
    rows = read_index(data)
    size = read_metadata(data)["config"]["image_size"]
    by_group: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for row in rows:
        by_group[row["group"]].append(row)
    out = {}
    for group, group_rows in by_group.items():
        stats = [mask_stats(load_image(image_path(data, r, mask=True), None, mask=True)[0] > 127)
                 for r in group_rows]
        sides = [s for s, _ in stats]
        scales = sorted({r.get("pixels_per_metre") for r in group_rows}, key=str)
        ppm = scales[0] if len(scales) == 1 else None
        out[group] = {
            "scenes": len(group_rows),
            "pixels_per_metre": ppm, "scales_in_group": len(scales),
            "block_short_side_px_at_64": None if ppm is None else round(ppm * NETWORK_INPUT / size, 2),
            "median_mask_side": round(statistics.median(sides), 3),
            "min_mask_side": round(min(sides), 3),
            "border_scenes": sum(b for _, b in stats),
        }
    return out


def print_table(name: str, table: dict[str, dict[str, Any]]) -> None:
    print(f"\n{name}")
    print(f"{'group':15s} {'scenes':>6s} {'px/m':>7s} {'block@64':>8s} {'median':>6s} {'min':>5s} "
          f"{'border':>6s}")
    for g, t in table.items():
        ppm = "-" if t["pixels_per_metre"] is None else f"{t['pixels_per_metre']:.2f}"
        blk = "-" if t["block_short_side_px_at_64"] is None else f"{t['block_short_side_px_at_64']:.1f}"
        print(f"{g:15s} {t['scenes']:6d} {ppm:>7s} {blk:>8s} {t['median_mask_side']:6.2f} "
              f"{t['min_mask_side']:5.2f} {t['border_scenes']:6d}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", type=Path, nargs="+", help="dataset folders")
    p.add_argument("--out", type=Path, default=Path("bench/results"))
    a = p.parse_args()
    for data in a.data:
        table = group_table(data)
        print_table(str(data), table)
        meta = read_metadata(data)
        result = {
            "dataset": str(data), "config": meta["config"],
            "camera": {k: v for k, v in meta.get("generator", {}).items() if "camera" in k
                       or k == "pixels_per_metre"},
            "groups": table,
            "targets": {"median_mask_side_at_least": MEDIAN_TARGET, "border_scenes": 0},
            "provenance": provenance(cells=False),
        }
        path = a.out / f"framing-{data.name}.json"
        atomic_write_text(path, json.dumps(result, indent=2) + "\n")
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
