"""Figures of a tower dataset: a contact sheet of towers with their simulated labels."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from goalrl.core.figures import pyplot, save_png
from goalrl.towers.layout import image_path, load_image, read_index

STABLE_COLOUR = "#1a7f37"
UNSTABLE_COLOUR = "#c62828"
TILE_INCHES = 2.0  # size of one tower on the sheet
DPI = 100


def pick_rows(rows: list[dict[str, Any]], n: int) -> list[dict[str, Any]]:
    """``n`` rows spread evenly over the dataset (so every group shows), in dataset order."""
    if n >= len(rows):
        return list(rows)
    picks = np.linspace(0, len(rows) - 1, n).round().astype(int)
    return [rows[i] for i in picks]


def contact_sheet(data_dir: str | Path, out_png: str | Path, n: int = 16) -> Path:
    """Draw ``n`` towers of ``data_dir`` in a grid, each titled with its group and label.

    Title colour: green = stable, red = unstable (labels from simulation). Writes ``out_png``
    atomically and returns its path. FileNotFoundError if ``data_dir`` is not a dataset.
    """
    plt = pyplot()

    if n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    root = Path(data_dir)
    rows = read_index(root)
    chosen = pick_rows(rows, n)
    cols = math.ceil(math.sqrt(len(chosen)))
    lines = math.ceil(len(chosen) / cols)
    fig, axes = plt.subplots(lines, cols, figsize=(cols * TILE_INCHES, lines * TILE_INCHES + 0.4), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, row in zip(axes.flat, chosen, strict=False):
        _tile(ax, root, row)
    fig.suptitle(f"{root.name}: {len(chosen)} of {len(rows)} towers (green stable, red unstable)")
    fig.tight_layout()
    return save_png(fig, out_png, dpi=DPI, metadata={"Software": None})


def _tile(ax: Any, root: Path, row: dict[str, Any]) -> None:
    ax.imshow(load_image(image_path(root, row), None, mask=False).transpose(1, 2, 0))
    label = "stable" if row["stable"] else "unstable"
    colour = STABLE_COLOUR if row["stable"] else UNSTABLE_COLOUR
    ax.set_title(f"{row['group']}\n{label}", fontsize=8, color=colour)

