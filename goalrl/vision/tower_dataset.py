"""Read a tower dataset as a torch ``Dataset`` of (image, label, metadata)."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from PIL import Image
from torch.utils.data import Dataset

SPLITS = ("train", "test")
INDEX = Path("images") / "metadata.jsonl"


class TowerDataset(Dataset):
    """One split of a dataset folder written by ``goalrl data generate``.

    Item ``i`` is ``(image, label, meta)``: image float32 ``[3, H, W]`` in [0, 1] (``masks=True``:
    the foreground mask, ``[1, H, W]`` in {0, 1}), resized to ``image_size`` px square when given
    (bilinear for RGB, nearest for masks); label long scalar, 1 = stable; meta a flat dict
    ``{"id", "group", "index", "max_displacement"}`` (batches with the default collate).
    ``transform`` is applied to the image tensor last. ``rows`` holds the full metadata rows
    (blocks included), ``ids`` the scene ids, ``paths(i)`` the files of item ``i``.
    """

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        groups: Sequence[str] | None = None,
        image_size: int | None = None,
        masks: bool = False,
        transform: Callable[[torch.Tensor], torch.Tensor] | None = None,
    ) -> None:
        if split not in SPLITS:
            raise ValueError(f"split must be 'train' or 'test', got {split!r}")
        if image_size is not None and (isinstance(image_size, bool) or not isinstance(image_size, int) or image_size < 1):
            raise ValueError(f"image_size must be a positive integer or None, got {image_size!r}")
        self.root = Path(root)
        self.split, self.image_size, self.masks, self.transform = split, image_size, masks, transform
        self.rows = _select(read_rows(self.root), split, groups)

    @property
    def ids(self) -> list[str]:
        """Scene ids in item order."""
        return [r["id"] for r in self.rows]

    @property
    def labels(self) -> torch.Tensor:
        """All labels, long ``[N]`` (1 = stable)."""
        return torch.tensor([int(r["stable"]) for r in self.rows], dtype=torch.long)

    def paths(self, i: int) -> dict[str, Path]:
        """Files of item ``i``: "image" (RGB before), "mask", "after" (RGB after simulation)."""
        sid = self.rows[i]["id"]
        return {
            "image": self.root / "images" / self.rows[i]["file_name"],
            "mask": self.root / "masks" / f"{sid}.png",
            "after": self.root / "after" / f"{sid}.png",
        }

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor, dict[str, Any]]:
        row = self.rows[i]
        path = self.paths(i)["mask" if self.masks else "image"]
        image = load_image(path, self.image_size, self.masks)
        if self.transform is not None:
            image = self.transform(image)
        meta = {k: row[k] for k in ("id", "group", "index", "max_displacement")}
        return image, torch.tensor(int(row["stable"]), dtype=torch.long), meta


def load_image(path: Path, size: int | None, mask: bool) -> torch.Tensor:
    """A PNG as float32 ``[C, H, W]`` in [0, 1] (C = 1 for masks), optionally resized square."""
    if not path.is_file():
        raise FileNotFoundError(f"image not found: {path}")
    with Image.open(path) as raw:
        img = raw.convert("L" if mask else "RGB")
    if size is not None and img.size != (size, size):
        resample = Image.Resampling.NEAREST if mask else Image.Resampling.BILINEAR
        img = img.resize((size, size), resample)
    arr = np.asarray(img, dtype=np.float32) / 255.0
    arr = arr[None] if mask else arr.transpose(2, 0, 1)
    return torch.from_numpy(np.ascontiguousarray(arr))


def read_rows(root: Path) -> list[dict[str, Any]]:
    """All rows of ``root/images/metadata.jsonl``; FileNotFoundError naming a missing dataset."""
    index = root / INDEX
    if not index.is_file():
        raise FileNotFoundError(f"no tower dataset at {root}: {index} is missing")
    with index.open() as fh:
        return [json.loads(line) for line in fh if line.strip()]


def _select(rows: list[dict[str, Any]], split: str, groups: Sequence[str] | None) -> list[dict[str, Any]]:
    present = list(dict.fromkeys(r["group"] for r in rows))
    if groups is not None:
        missing = [g for g in groups if g not in present]
        if missing:
            raise ValueError(f"groups not in the dataset: {', '.join(missing)}; present: {', '.join(present)}")
    wanted = set(present if groups is None else groups)
    return [r for r in rows if r["split"] == split and r["group"] in wanted]
