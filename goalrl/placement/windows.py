"""One scale for every mask the single-block classifier sees: a window of fixed size in metres.

Issue 16 asks for one camera scale: a block must have the same size in pixels in every training
scene and every test query. The fixed camera gives each training scene a known
``pixels_per_metre`` (its ``metadata.jsonl`` row), and a test query's scale follows from the
block's size in pixels (``placement.scenes.block_pixels``; one training metre is one block unit).
Both are brought to ``PX_PER_M`` and cut to a ``SIDE`` x ``SIDE`` px window centred on the
foreground's bounding box, by the same function (``metric_window``), so the classifier sees
training scenes and candidate masks at one scale and one framing.

At the fixed camera's 60 m a 224 px render gives 5.92 px/m, 1.7 px per block side at a 64 px
network input, too coarse to tell candidates 1/3 block length apart. The window keeps the scale
fixed but spends the pixels on the scene: 8 px per block side in a 16 m (128 px) window, which
holds every single-layer scene of up to 7 blocks the placement experiment uses.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from goalrl.core.io import atomic_write_bytes, atomic_write_text
from goalrl.towers.layout import (
    MASKS,
    METADATA_NAME,
    SUMMARY_NAME,
    image_path,
    index_path,
    png_path,
    read_index,
    write_index,
)

PX_PER_M = 8.0  # px per training metre: one block side (1 m) is 8 px
SIDE = 128  # px: window side, 16 m (5.3 block lengths)
WINDOW_NAME = "window.json"  # what a windowed dataset records of its source and window


def metric_window(mask: np.ndarray, px_per_m: float, px_per_m_out: float = PX_PER_M,
                  side: int = SIDE) -> np.ndarray:
    """``mask`` (bool or uint8 0-255, (H, W)) resized from ``px_per_m`` to ``px_per_m_out`` (area
    filter, grey edges) and cut to ``side`` x ``side`` px centred on its foreground's bounding box,
    padded with background; uint8 (side, side). ValueError for an empty mask or a bad scale."""
    if not px_per_m > 0 or not px_per_m_out > 0:
        raise ValueError(f"pixel scales must be positive, got {px_per_m} and {px_per_m_out}")
    grey = mask.astype(np.uint8) * 255 if mask.dtype == bool else mask.astype(np.uint8)
    f = px_per_m_out / px_per_m
    h, w = grey.shape
    size = (max(1, round(w * f)), max(1, round(h * f)))
    scaled = cv2.resize(grey, size, interpolation=cv2.INTER_AREA if f < 1 else cv2.INTER_LINEAR)
    ys, xs = np.nonzero(scaled >= 128)
    if len(xs) == 0:
        raise ValueError("the mask is empty at this scale (is the structure visible?)")
    x0 = round((xs.min() + xs.max()) / 2 - side / 2)
    y0 = round((ys.min() + ys.max()) / 2 - side / 2)
    pad = side
    padded = np.pad(scaled, pad)
    return padded[y0 + pad:y0 + pad + side, x0 + pad:x0 + pad + side].copy()


def window_dataset(src: Path, dst: Path, px_per_m_out: float = PX_PER_M, side: int = SIDE,
                   progress: bool = True) -> Path:
    """Write ``dst``: the masks of dataset ``src`` (fixed camera) through ``metric_window``, with
    ``src``'s index, metadata and summary; RGB and after frames are not copied. Done once: a
    ``dst`` whose ``window.json`` matches is returned as it is."""
    want = {"source": str(src), "px_per_m": px_per_m_out, "side": side}
    if _window_of(dst) == want and index_path(dst).is_file():
        return dst
    rows = read_index(src)
    for row in tqdm(rows, desc=f"window {Path(src).name}", disable=not progress, leave=False):
        ppm = row.get("pixels_per_metre")
        if ppm is None:
            raise ValueError(f"{src}: row {row['id']} has no pixels_per_metre (a fit-camera dataset?); "
                             "make the training data with --camera fixed")
        path = image_path(src, row, mask=True)
        mask = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if mask is None:
            raise FileNotFoundError(f"mask not found or unreadable: {path}")
        ok, buf = cv2.imencode(".png", metric_window(mask, float(ppm), px_per_m_out, side))
        if not ok:
            raise ValueError(f"could not encode the window of {row['id']}")
        atomic_write_bytes(png_path(dst, MASKS, str(row["id"])), buf.tobytes())
    for name in (METADATA_NAME, SUMMARY_NAME):
        if (Path(src) / name).is_file():
            atomic_write_text(Path(dst) / name, (Path(src) / name).read_text())
    write_index(dst, [{**row, "pixels_per_metre": px_per_m_out} for row in rows])
    atomic_write_text(Path(dst) / WINDOW_NAME, json.dumps(want, indent=1) + "\n")
    return dst


def _window_of(root: Path) -> dict[str, Any] | None:
    path = Path(root) / WINDOW_NAME
    return json.loads(path.read_text()) if path.is_file() else None
