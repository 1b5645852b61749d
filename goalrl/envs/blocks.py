"""Target-stacking blocks on the grid map, their integer codes, and the Scene they make in metres.

Grid convention: ``grid[row, col]`` with row 0 at the top of the scene and column 0 at the left; a
cell is one block height. A block is 5 x 1 cells lying (``LYING``) or 1 x 5 standing (``STANDING``)
in the front view; in 3D it is ``BLOCK_DEPTH_CELLS`` cells deep (l:w:h = 5:2:1, the paper's ratio).
A placement ``(orient, row, col)`` names the block's top-left cell.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from goalrl.scene import Block, Scene

LYING, STANDING = 0, 1
ORIENT_NAMES = ("lying", "standing")
BLOCK_LENGTH_CELLS = 5  # l / h
BLOCK_DEPTH_CELLS = 2  # w / h
CELL_SIZE = 0.05  # m: one grid cell = one block height (block 0.25 x 0.10 x 0.05 m)
BLOCK_ROWS = (1, BLOCK_LENGTH_CELLS)  # rows covered, indexed by orientation
BLOCK_COLS = (BLOCK_LENGTH_CELLS, 1)  # columns covered, indexed by orientation

Placement = tuple[int, int, int]  # (orient, row, col) of the top-left cell


def block_cells(orient: int, row: int, col: int) -> list[tuple[int, int]]:
    """The (row, col) cells a block covers."""
    return [
        (row + dr, col + dc)
        for dr in range(BLOCK_ROWS[orient])
        for dc in range(BLOCK_COLS[orient])
    ]


def paint(placements: Iterable[Placement], grid_size: tuple[int, int]) -> np.ndarray:
    """Occupancy grid uint8 [H, W] of ``placements``; ValueError when one leaves the grid or two overlap."""
    h, w = grid_size
    grid = np.zeros((h, w), dtype=np.uint8)
    for k, (orient, row, col) in enumerate(placements):
        if row < 0 or col < 0 or row + BLOCK_ROWS[orient] > h or col + BLOCK_COLS[orient] > w:
            raise ValueError(f"block {k} {ORIENT_NAMES[orient]} at ({row}, {col}) leaves the {h}x{w} grid")
        for r, c in block_cells(orient, row, col):
            if grid[r, c]:
                raise ValueError(f"block {k} overlaps another block at cell ({r}, {c})")
            grid[r, c] = 1
    return grid


def code_base(grid_size: tuple[int, int]) -> int:
    """Number of distinct block codes + 1 (code 0 means "no block")."""
    h, w = grid_size
    return 2 * h * w + 1


def encode(orient: int, row: int, col: int, grid_size: tuple[int, int]) -> int:
    """Integer code >= 1 of a placement (the env's vectorized form of the same formula)."""
    h, w = grid_size
    return 1 + orient * h * w + row * w + col


def decode(code: int, grid_size: tuple[int, int]) -> Placement:
    """Inverse of ``encode``."""
    h, w = grid_size
    orient, rest = divmod(int(code) - 1, h * w)
    row, col = divmod(rest, w)
    return orient, row, col


def scene_of(placements: Sequence[Placement], grid_size: tuple[int, int], cell: float = CELL_SIZE) -> Scene:
    """The blocks as a Scene in metres: ground at z = 0, scene centred on x = 0, depth plane y = 0."""
    h, w = grid_size
    blocks = []
    for orient, row, col in placements:
        rows, cols = BLOCK_ROWS[orient], BLOCK_COLS[orient]
        bottom = h - row - rows  # cells above the ground
        center = ((col + cols / 2 - w / 2) * cell, 0.0, (bottom + rows / 2) * cell)
        blocks.append(Block(center=center, size=(cols * cell, BLOCK_DEPTH_CELLS * cell, rows * cell)))
    return Scene(blocks=tuple(blocks), meta={"grid_size": [h, w], "cell_size": cell})
