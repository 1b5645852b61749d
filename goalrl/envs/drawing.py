"""Orthographic front-view images of grid-map structures (the paper shows the target as an image)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from goalrl.envs.blocks import BLOCK_COLS, BLOCK_ROWS, Placement

SKY = (235, 238, 242)  # RGB of empty cells
WOOD = (196, 148, 92)  # RGB of a block's face
EDGE = (92, 60, 30)  # RGB of a block's outline
GROUND = (90, 90, 90)  # RGB of the ground line under the grid


def render_grid(placements: Sequence[Placement], grid_size: tuple[int, int], cell_px: int = 16) -> np.ndarray:
    """RGB uint8 [H * cell_px + ground, W * cell_px, 3]: each block a wooden rectangle with an outline.

    The ground is a band of ``max(1, cell_px // 8)`` pixels under the last row.
    """
    if cell_px < 2:
        raise ValueError(f"cell_px must be >= 2, got {cell_px}")
    h, w = grid_size
    band = max(1, cell_px // 8)
    img = np.empty((h * cell_px + band, w * cell_px, 3), dtype=np.uint8)
    img[:] = SKY
    img[h * cell_px :] = GROUND
    for orient, row, col in placements:
        top, left = row * cell_px, col * cell_px
        bottom, right = top + BLOCK_ROWS[orient] * cell_px, left + BLOCK_COLS[orient] * cell_px
        img[top:bottom, left:right] = EDGE
        img[top + 1 : bottom - 1, left + 1 : right - 1] = WOOD
    return img
