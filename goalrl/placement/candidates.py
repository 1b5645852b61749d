"""Candidate placements of one more block on a single-layer structure, from a foreground mask.

The paper's test-time procedure ("Prediction on Real World Data"): subtract an image of the empty
scene to get the structure's foreground mask; take the top-most horizontal boundary as the
stacking surface; divide it evenly into 9 horizontal and 5 vertical candidate placements; draw the
added block into the mask for each candidate; let the mask-trained stability classifier score each
candidate mask; place where it predicts stable. Pure numpy / OpenCV: no physics engine.

Pixel frame: (x, y) = (column, row) of the image, y grows downwards; a mask is bool (H, W).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from goalrl.core.io import atomic_write_bytes

DIFF_THRESHOLD = 40  # grey levels (0-255): larger per-pixel colour change = foreground
MORPH_KERNEL = 5  # px: side of the square opening / closing kernel (removes specks and holes)
SURFACE_TOLERANCE = 2  # px: a horizontal run's top edge may wander this much (mask noise)
MIN_SURFACE_WIDTH = 3  # px: narrower runs are ignored (jagged edges)
N_HORIZONTAL = 9  # candidates per surface with the block lying (the paper)
N_VERTICAL = 5  # candidates per surface with the block standing (the paper)
CONFIGURATIONS = ("horizontal", "vertical")
# the training camera fits the scene into 1 / FRAME_MARGIN (1.15) of the image side
FRAME_CROP_MARGIN = 0.075

Scorer = Callable[[list[Path]], Sequence[float]]  # candidate mask files -> P(stable) each


@dataclass(frozen=True)
class Surface:
    """The stacking surface: image row ``y`` of its top edge, columns ``x0`` to ``x1`` inclusive."""

    y: int
    x0: int
    x1: int

    @property
    def width(self) -> int:
        return self.x1 - self.x0 + 1


@dataclass(frozen=True)
class Candidate:
    """One placement: the block's pixel box [x0, x1) x [y0, y1) resting on the surface."""

    configuration: str
    index: int
    center_x: float
    x0: int
    y0: int
    x1: int
    y1: int


def foreground_mask(image: np.ndarray, background: np.ndarray,
                    threshold: int = DIFF_THRESHOLD, kernel: int = MORPH_KERNEL) -> np.ndarray:
    """bool (H, W) mask where ``image`` differs from ``background`` (both uint8 (H, W[, 3])).

    absdiff, largest change over the colour channels, threshold, then morphological opening
    (drops specks) and closing (fills pinholes) with a ``kernel`` x ``kernel`` square.
    """
    if image.shape != background.shape:
        raise ValueError(f"image {image.shape} and background {background.shape} differ in shape")
    diff = cv2.absdiff(image, background)
    if diff.ndim == 3:
        diff = diff.max(axis=2)
    _, fg = cv2.threshold(diff.astype(np.uint8), threshold, 255, cv2.THRESH_BINARY)
    k = np.ones((kernel, kernel), np.uint8)
    fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, k)
    fg = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, k)
    return fg > 0


def column_tops(mask: np.ndarray) -> np.ndarray:
    """Row of the first foreground pixel in each column, shape (W,) int; H where a column is empty."""
    h = mask.shape[0]
    any_fg = mask.any(axis=0)
    return np.where(any_fg, mask.argmax(axis=0), h)


def top_surface(mask: np.ndarray, tolerance: int = SURFACE_TOLERANCE,
                min_width: int = MIN_SURFACE_WIDTH) -> Surface:
    """The highest horizontal run of the mask's upper boundary (ties: the widest).

    A run is a maximal set of adjacent columns whose top edges stay within ``tolerance`` px of the
    run's first column; its ``y`` is the lowest (largest) row among them, where a block would rest.
    """
    tops = column_tops(mask)
    runs = [r for r in _runs(tops, mask.shape[0], tolerance) if r.width >= min_width]
    if not runs:
        raise ValueError("the mask has no horizontal surface (is the structure visible?)")
    return min(runs, key=lambda r: (r.y, -r.width))


def make_candidates(surface: Surface, block_px: tuple[float, float],
                    n_horizontal: int = N_HORIZONTAL, n_vertical: int = N_VERTICAL) -> list[Candidate]:
    """Candidates evenly spaced along ``surface``: the surface is cut into n equal parts and the
    block is centred on each part, lying ("horizontal") or standing ("vertical").

    block_px: the block's (long, short) side in pixels as seen by the camera.
    """
    long_px, short_px = block_px
    if min(long_px, short_px) <= 0:
        raise ValueError(f"block_px must be positive, got {block_px}")
    out: list[Candidate] = []
    for config, n, (w, h) in (("horizontal", n_horizontal, (long_px, short_px)),
                              ("vertical", n_vertical, (short_px, long_px))):
        step = surface.width / n
        for i in range(n):
            cx = surface.x0 + (i + 0.5) * step
            x0 = round(cx - w / 2)
            out.append(Candidate(config, i, cx, x0, round(surface.y - h), x0 + round(w), surface.y))
    return out


def candidate_mask(mask: np.ndarray, candidate: Candidate) -> np.ndarray:
    """The structure's mask with the candidate block drawn in (clipped to the image), bool (H, W)."""
    out = mask.copy()
    h, w = mask.shape
    y0, y1 = max(0, candidate.y0), min(h, candidate.y1)
    x0, x1 = max(0, candidate.x0), min(w, candidate.x1)
    out[y0:y1, x0:x1] = True
    return out


def square_crop(masks: Sequence[np.ndarray], margin: float = 0.15) -> list[np.ndarray]:
    """Crop every mask to one common square around the union of their foreground.

    ``margin``: extra border as a fraction of the union's larger side. Pads with background where
    the square leaves the image, so the structure sits framed the way the training renders are.
    """
    union = np.logical_or.reduce(np.stack(masks))
    ys, xs = np.nonzero(union)
    if len(xs) == 0:
        raise ValueError("all masks are empty")
    side = round(max(np.ptp(xs), np.ptp(ys)) * (1 + 2 * margin)) + 1
    cx, cy = (xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2
    x0, y0 = round(cx - side / 2), round(cy - side / 2)
    pad = side
    return [np.pad(m, pad)[y0 + pad:y0 + pad + side, x0 + pad:x0 + pad + side] for m in masks]


def write_masks(masks: Sequence[np.ndarray], out_dir: str | os.PathLike[str],
                prefix: str = "candidate") -> list[Path]:
    """Write masks (bool, or uint8 grey) as grey PNGs (255 = foreground), atomically; return the
    paths in order."""
    out = Path(out_dir)
    paths = []
    for i, m in enumerate(masks):
        grey = m.astype(np.uint8) * 255 if m.dtype == bool else m.astype(np.uint8)
        ok, buf = cv2.imencode(".png", grey)
        if not ok:
            raise ValueError(f"could not encode mask {i}")
        path = out / f"{prefix}_{i:03d}.png"
        atomic_write_bytes(path, buf.tobytes())
        paths.append(path)
    return paths


def rank(candidates: Sequence[Candidate], scores: Sequence[float]) -> list[tuple[Candidate, float]]:
    """(candidate, P(stable)) pairs, most stable first; equal scores keep the input order."""
    if len(candidates) != len(scores):
        raise ValueError(f"{len(candidates)} candidates but {len(scores)} scores")
    order = sorted(range(len(scores)), key=lambda i: -float(scores[i]))
    return [(candidates[i], float(scores[i])) for i in order]


def score_candidates(mask: np.ndarray, candidates: Sequence[Candidate], scorer: Scorer,
                     out_dir: str | os.PathLike[str], crop: bool = True,
                     px_per_m: float | None = None) -> list[float]:
    """P(stable) of each candidate: its mask written under ``out_dir`` and handed to ``scorer``, e.g.
    ``lambda paths: goalrl.vision.predict.predict_images(run_dir, paths, masks=True)``.

    ``px_per_m`` (the image's pixels per training metre) given: each candidate mask goes through
    ``placement.windows.metric_window``, the one scale and framing of the windowed training data.
    Else ``crop``: each candidate mask is cut to its own square around structure + block, with the
    margin of the fit camera (a zoom per query, as the fit-camera training renders were framed)."""
    masks = [candidate_mask(mask, c) for c in candidates]
    if px_per_m is not None:
        from goalrl.placement.windows import metric_window

        masks = [metric_window(m, px_per_m) for m in masks]
    elif crop:
        masks = [square_crop([m], margin=FRAME_CROP_MARGIN)[0] for m in masks]
    paths = write_masks(masks, out_dir)
    scores = [float(s) for s in scorer(paths)]
    if len(scores) != len(candidates):
        raise ValueError(f"scorer returned {len(scores)} scores for {len(candidates)} masks")
    return scores


def _runs(tops: np.ndarray, empty: int, tolerance: int) -> list[Surface]:
    """Maximal runs of adjacent non-empty columns whose tops stay within ``tolerance`` px."""
    runs: list[Surface] = []
    start = None
    for x in range(len(tops) + 1):
        inside = x < len(tops) and tops[x] < empty
        if start is not None and (not inside or abs(int(tops[x]) - int(tops[start])) > tolerance):
            runs.append(Surface(int(tops[start:x].max()), start, x - 1))
            start = None
        if inside and start is None:
            start = x
    return runs
