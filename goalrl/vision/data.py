"""Load a tower dataset split into memory as uint8 tensors, preprocessed like every other reader.

The dataset's files, index and split selection belong to ``goalrl.towers.layout`` (DESIGN.md,
"Dataset on disk"); every image goes through ``goalrl.towers.layout.load_image`` (RGB, or the
foreground mask as one grey channel, resized to ``image_size`` x ``image_size`` with PIL's
antialiased bilinear filter), so training, evaluation, ``predict_images``, CAM/flow, the study and
placement all see the same pixels.

Two views (``side_dir``): each scene's image from the side view of the dataset, ``side_dir`` (a
``goalrl data view DATA --out DIR --azimuth 90 --own-scale``: the same scenes at the same scale and
elevation), is stacked after its front image as more channels (``[N, 2C, H, W]``), matched by scene
id (``side_rows``: a side view without one of the scenes, or where it has another label, split or
group, is an error).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import Tensor
from tqdm import tqdm

from goalrl.towers.layout import image_path, index_path, load_image, read_index, select_rows

SIDE_KEYS = ("group", "split", "stable")  # what a side view's row must share with the front's


@dataclass
class TensorSplit:
    """A split held in memory.

    images: uint8 ``[N, C, H, W]`` (C = 3 RGB, 1 mask; two views: 6 or 2, the front's channels
    first); labels: long ``[N]`` (1 = stable); groups / ids: per-image scene group and scene id;
    rows: the raw index rows (the front dataset's).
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


def load_split(
    data_dir: Path | str,
    split: str,
    groups: Sequence[str] | None,
    image_size: int,
    masks: bool,
    progress: bool = True,
    per_group: int | None = None,
    side_dir: Path | str | None = None,
) -> TensorSplit:
    """Load the images of ``split`` ("train" | "test") in ``groups`` into a ``TensorSplit``.

    ``per_group``: keep only the first this many rows (in index order) of each group.
    ``side_dir``: stack each scene's image of this side view after its own (``side_rows``).
    """
    data_dir = Path(data_dir)
    rows = split_rows(data_dir, split, groups, per_group)
    channels = 1 if masks else 3
    if side_dir is not None:
        return _two_views(data_dir, Path(side_dir), rows, split, image_size, masks, progress)
    images = torch.empty((len(rows), channels, image_size, image_size), dtype=torch.uint8)
    for i, row in enumerate(tqdm(rows, desc=f"load {split}", disable=not progress, leave=False)):
        images[i] = torch.from_numpy(load_image(image_path(data_dir, row, masks), image_size, masks))
    labels = torch.tensor([int(bool(r["stable"])) for r in rows], dtype=torch.long)
    return TensorSplit(images, labels, [r["group"] for r in rows], [str(r["id"]) for r in rows], rows)


def _two_views(data_dir: Path, side_dir: Path, rows: list[dict[str, Any]], split: str,
               image_size: int, masks: bool, progress: bool) -> TensorSplit:
    """``load_split`` of ``rows`` with each scene's side image stacked after its front image."""
    side = side_rows(data_dir, side_dir, rows)
    channels = 1 if masks else 3
    images = torch.empty((len(rows), 2 * channels, image_size, image_size), dtype=torch.uint8)
    pairs = zip(rows, side, strict=True)
    for i, (row, other) in enumerate(tqdm(pairs, total=len(rows), desc=f"load {split}",
                                          disable=not progress, leave=False)):
        images[i, :channels] = torch.from_numpy(
            load_image(image_path(data_dir, row, masks), image_size, masks))
        images[i, channels:] = torch.from_numpy(
            load_image(image_path(side_dir, other, masks), image_size, masks))
    labels = torch.tensor([int(bool(r["stable"])) for r in rows], dtype=torch.long)
    return TensorSplit(images, labels, [r["group"] for r in rows], [str(r["id"]) for r in rows], rows)


def side_rows(data_dir: Path | str, side_dir: Path | str,
              rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of the side view ``side_dir`` of the same scenes as ``rows`` (of ``data_dir``), in
    their order. FileNotFoundError when ``side_dir`` holds no dataset; ValueError when it lacks
    one of the scenes or gives one another group, split or label (it is not a view of them)."""
    index = index_path(side_dir)
    if not index.is_file():
        raise FileNotFoundError(
            f"no side view at {side_dir}: {index} is missing (draw it with: goalrl data view "
            f"{data_dir} --out {side_dir} --azimuth 90 --own-scale)")
    by_id = {str(r["id"]): r for r in read_index(side_dir)}
    missing = [str(r["id"]) for r in rows if str(r["id"]) not in by_id]
    if missing:
        raise ValueError(f"{side_dir} is not a view of {data_dir}: it has no scene {missing[0]} "
                         f"({len(missing)} of the {len(rows)} scenes asked for are missing)")
    out = []
    for row in rows:
        other = by_id[str(row["id"])]
        for key in SIDE_KEYS:
            if other.get(key) != row[key]:
                raise ValueError(f"{side_dir} is not a view of {data_dir}: scene {row['id']} has "
                                 f"{key} {other.get(key)!r} there and {row[key]!r} in {data_dir}")
        out.append(other)
    return out


def split_rows(data_dir: Path | str, split: str, groups: Sequence[str] | None,
               per_group: int | None = None) -> list[dict[str, Any]]:
    """The index rows ``load_split`` loads; ValueError when there are none."""
    rows = select_rows(read_index(Path(data_dir)), split, groups)
    if per_group is not None:
        rows = _first_per_group(rows, per_group)
    if not rows:
        raise ValueError(f"no {split} images in {data_dir} for groups {groups}")
    return rows


MAX_SPLIT_BYTES = 16 << 30  # the train and test splits are held in memory whole, as uint8


def check_split_memory(data_dir: Path | str, train_groups: Sequence[str] | None,
                       test_groups: Sequence[str] | None, image_size: int, masks: bool,
                       per_group: int | None = None, side_dir: Path | str | None = None) -> int:
    """Bytes the train and test splits take at ``image_size``; ValueError (before anything is
    loaded or written) above ``MAX_SPLIT_BYTES``. ``side_dir``: with its side images (checked to
    be a view of the same scenes first, ``side_rows``)."""
    train = split_rows(data_dir, "train", train_groups, per_group)
    test = split_rows(data_dir, "test", test_groups)
    if side_dir is not None:
        side_rows(data_dir, side_dir, train + test)
    n = len(train) + len(test)
    need = n * (1 if masks else 3) * (1 if side_dir is None else 2) * image_size * image_size
    if need > MAX_SPLIT_BYTES:
        raise ValueError(f"--image-size {image_size}: the {n} train and test images would take "
                         f"{need / (1 << 30):.3g} GiB in memory, more than "
                         f"{MAX_SPLIT_BYTES / (1 << 30):.3g} GiB; lower --image-size or --train-per-group")
    return need


def _first_per_group(rows: list[dict[str, Any]], n: int) -> list[dict[str, Any]]:
    """The first ``n`` rows of each group, keeping index order."""
    seen: dict[str, int] = {}
    kept = []
    for row in rows:
        if seen.get(row["group"], 0) < n:
            seen[row["group"]] = seen.get(row["group"], 0) + 1
            kept.append(row)
    return kept
