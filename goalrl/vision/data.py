"""Load a tower dataset split into memory as uint8 tensors, with one preprocessing for all callers.

Training, evaluation and ``predict_images`` all go through ``load_image``: RGB (or the foreground
mask as one grey channel) resized to ``image_size`` x ``image_size`` with PIL's (antialiased)
bilinear filter. The dataset index is ``DIR/images/metadata.jsonl`` (one row per scene: ``file_name``,
``id``, ``group``, ``split``, ``stable``, ...), the on-disk layout in DESIGN.md; masks live in
``DIR/masks/<id>.png``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from PIL import Image
from torch import Tensor
from tqdm import tqdm

INDEX_NAME = "images/metadata.jsonl"


@dataclass
class TensorSplit:
    """A split held in memory.

    images: uint8 ``[N, C, H, W]`` (C = 3 RGB, 1 mask); labels: long ``[N]`` (1 = stable);
    groups / ids: per-image scene group and scene id; rows: the raw index rows.
    """

    images: Tensor
    labels: Tensor
    groups: list[str]
    ids: list[str]
    rows: list[dict[str, Any]]

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def subset(self, idx: Sequence[int]) -> TensorSplit:
        """The images at positions ``idx``, in that order."""
        index = torch.as_tensor(list(idx), dtype=torch.long)
        pick = [int(i) for i in index]
        return TensorSplit(
            self.images[index],
            self.labels[index],
            [self.groups[i] for i in pick],
            [self.ids[i] for i in pick],
            [self.rows[i] for i in pick],
        )


def load_image(path: Path | str, image_size: int, mask: bool) -> np.ndarray:
    """One image as uint8 ``[C, image_size, image_size]`` (C = 1 for a mask, else 3)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"image not found: {path}")
    with Image.open(path) as raw:
        img = raw.convert("L" if mask else "RGB")
    if img.size != (image_size, image_size):
        img = img.resize((image_size, image_size), Image.Resampling.BILINEAR)
    arr = np.array(img, dtype=np.uint8)
    return arr[None] if mask else arr.transpose(2, 0, 1).copy()


def read_index(data_dir: Path | str) -> list[dict[str, Any]]:
    """Rows of ``DIR/images/metadata.jsonl``; raises FileNotFoundError naming a missing dataset."""
    index = Path(data_dir) / INDEX_NAME
    if not index.is_file():
        raise FileNotFoundError(f"no dataset at {data_dir}: {index} is missing")
    with index.open() as fh:
        return [json.loads(line) for line in fh if line.strip()]


def dataset_groups(data_dir: Path | str) -> list[str]:
    """Scene groups present in the dataset, in first-seen order."""
    return list(dict.fromkeys(row["group"] for row in read_index(data_dir)))


def select_rows(
    rows: list[dict[str, Any]], split: str, groups: Sequence[str] | None
) -> list[dict[str, Any]]:
    """Rows of ``split`` whose group is in ``groups`` (None = all); unknown groups are an error."""
    present = set(row["group"] for row in rows)
    if groups is not None:
        missing = [g for g in groups if g not in present]
        if missing:
            raise ValueError(f"groups not in dataset: {missing}; present: {sorted(present)}")
    wanted = set(groups) if groups is not None else present
    return [r for r in rows if r["split"] == split and r["group"] in wanted]


def image_path(data_dir: Path, row: dict[str, Any], mask: bool) -> Path:
    """Path of a row's RGB image (``images/<file_name>``) or its mask (``masks/<id>.png``)."""
    if mask:
        return data_dir / "masks" / f"{row['id']}.png"
    return data_dir / "images" / row["file_name"]


def load_split(
    data_dir: Path | str,
    split: str,
    groups: Sequence[str] | None,
    image_size: int,
    masks: bool,
    progress: bool = True,
    per_group: int | None = None,
) -> TensorSplit:
    """Load the images of ``split`` ("train" | "test") in ``groups`` into a ``TensorSplit``.

    ``per_group``: keep only the first this many rows (in index order) of each group.
    """
    if split not in ("train", "test"):
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    data_dir = Path(data_dir)
    rows = select_rows(read_index(data_dir), split, groups)
    if per_group is not None:
        rows = _first_per_group(rows, per_group)
    if not rows:
        raise ValueError(f"no {split} images in {data_dir} for groups {groups}")
    channels = 1 if masks else 3
    images = torch.empty((len(rows), channels, image_size, image_size), dtype=torch.uint8)
    for i, row in enumerate(tqdm(rows, desc=f"load {split}", disable=not progress, leave=False)):
        images[i] = torch.from_numpy(load_image(image_path(data_dir, row, masks), image_size, masks))
    labels = torch.tensor([int(bool(r["stable"])) for r in rows], dtype=torch.long)
    return TensorSplit(images, labels, [r["group"] for r in rows], [str(r["id"]) for r in rows], rows)


def _first_per_group(rows: list[dict[str, Any]], n: int) -> list[dict[str, Any]]:
    """The first ``n`` rows of each group, keeping index order."""
    seen: dict[str, int] = {}
    kept = []
    for row in rows:
        if seen.get(row["group"], 0) < n:
            seen[row["group"]] = seen.get(row["group"], 0) + 1
            kept.append(row)
    return kept
