"""The heightmap "dropper" tower generator: towers as the paper built them (Battaglia et al. 2013).

The paper builds towers "with non-overlapping geometrical constraint in a bottom-up manner" on the
scene framework of Battaglia et al. (2013); this follows the facts of that framework's public tower
demo (written anew here). A table is covered by a heightmap of square cells; blocks are dropped one
at a time, each at a spot drawn uniformly from every *locally supported* landing spot:

- the block's footprint, rounded out to whole cells, must not cut into any cell higher than the
  landing height (so blocks never interpenetrate: blocks whose footprints meet share a cell), and
- the ``SUPPORT_PATCH`` x ``SUPPORT_PATCH`` cells around its centre must all sit exactly at the
  landing height (the centre is over a fully supported patch; the rest may overhang).

The landing height is the highest cell under the footprint; the block lands exactly on it
(z = support height + half its height) and its cells are raised to its top.

Blocks are 3:1:1 (``sampling.BLOCK_SIZE``; NonUni scaled as by ``sampling.block_size``) in three
orientations, drawn with equal probability: lying across the view (long side along x), upright
(long side vertical) and lying in depth (long side along y). Like the framework's two modes:

- 2D (single layer, Tetris-like): the framework's table of 4 x 1 block widths, every block in the
  y = 0 plane, the first two orientations only; the heightmap is one row of cells along x.
- 3D (multi-layer): all three orientations on a table of 4 x 4 block widths, so blocks stand side by
  side and behind one another and a tower of n blocks is lower than a 2D one. (The framework's
  3 x 3 table fits a block lying across only at x = 0 and a NonUni one longer than 3 widths not at
  all; ours keeps the 2D table's width, so a lying block has the room it has in 2D, and is as
  deep as it is wide, so the in-depth orientation has the same room.)

Resolution and patch are the framework's in block units: cells of 1/10 block width (its 0.02 m on
0.2 m blocks) and a 4 x 4-cell patch (0.4 block widths square). A tower that runs out of landing
spots (a lying block finds no flat patch at the top of its footprint) is started again from the
same generator, as the framework retries.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from goalrl.scene import Block, Scene
from goalrl.towers.sampling import BLOCK_SIZE, PLACEMENT_GROUPS, block_size, parse_group

BLOCK_WIDTH = BLOCK_SIZE[1]  # m: one block width, the unit of the table and the cells
RESOLUTION = BLOCK_WIDTH / 10  # m: side of a heightmap cell
SUPPORT_PATCH = 4  # cells: side of the patch under a block's centre that must be fully supported
TABLE = {"2D": (4 * BLOCK_WIDTH, BLOCK_WIDTH), "3D": (4 * BLOCK_WIDTH, 4 * BLOCK_WIDTH)}  # m (x, y)
ORIENTATIONS = {"2D": ("across", "upright"), "3D": ("across", "upright", "depth")}
HEIGHT_TOL = 1e-9  # m: a patch cell this close to the landing height supports the block
MAX_RESTARTS = 100  # towers started again at most when no landing spot is left


def sample_dropper(group: str, rng: np.random.Generator) -> Scene:
    """One tower of ``group`` dropped block by block from ``rng``; passes ``Scene.validate()``.

    ValueError for an unknown group or a placement group (those are built by
    ``placement_groups.sample_placement``); RuntimeError if no tower fits in ``MAX_RESTARTS``.
    """
    spec = parse_group(group)
    if group in PLACEMENT_GROUPS:
        raise ValueError(f"{group!r} is a placement group; the dropper builds the 16 scene groups")
    for _ in range(MAX_RESTARTS):
        table = _Table.empty(spec.depth)
        blocks = []
        for _ in range(spec.n_blocks):
            block = table.drop(_oriented(block_size(spec.uniform, rng), spec.depth, rng), rng)
            if block is None:
                break
            blocks.append(block)
        else:
            return Scene(tuple(blocks), meta={"group": group})
    raise RuntimeError(f"no {group} tower found room on the table in {MAX_RESTARTS} tries")


def _oriented(
    size: tuple[float, float, float], depth: str, rng: np.random.Generator
) -> tuple[float, float, float]:
    """The box extents (x, y, z) of a block of ``size`` (long, short, short) in a random orientation."""
    long, short_a, short_b = size
    orientation = ORIENTATIONS[depth][int(rng.integers(len(ORIENTATIONS[depth])))]
    if orientation == "upright":
        return (short_a, short_b, long)
    if orientation == "depth":
        return (short_a, long, short_b)
    return size


class _Table:
    """The heightmap, two values per cell (x, y): ``top``, the highest block top over any part of
    the cell (nothing may cut into it), and ``floor``, the top of the block that covers the whole
    cell (a block's centre patch must be floor at its landing height: fully supported)."""

    def __init__(self, top: np.ndarray, floor: np.ndarray) -> None:
        self.top, self.floor = top, floor

    @classmethod
    def empty(cls, depth: str) -> _Table:
        nx = round(TABLE[depth][0] / RESOLUTION)
        ny = 1 if depth == "2D" else round(TABLE[depth][1] / RESOLUTION)
        return cls(np.zeros((nx, ny)), np.zeros((nx, ny)))

    def drop(self, extents: tuple[float, float, float], rng: np.random.Generator) -> Block | None:
        """Drop a block of ``extents`` on a uniformly drawn supported spot; None if there is none."""
        ax, ay = (_Axis.of(self.top.shape[k], extents[k] / 2) for k in range(2))
        if not len(ax.edges) or not len(ay.edges):
            return None
        land = _window_reduce(self.top, ax.outer, ay.outer, np.max)
        ok = _window_reduce(self.floor, ax.patch, ay.patch, np.min) >= land - HEIGHT_TOL
        spots = np.flatnonzero(ok)
        if not len(spots):
            return None
        i, j = (int(k) for k in np.unravel_index(int(rng.choice(spots)), ok.shape))
        z, up = float(land[i, j]), float(land[i, j]) + extents[2]
        self.top[ax.cells(ax.outer, i), ay.cells(ay.outer, j)] = up
        self.floor[ax.cells(ax.inner, i), ay.cells(ay.inner, j)] = up
        return Block((ax.centre(i), ay.centre(j), z + extents[2] / 2), extents)


def _window_reduce(heights: np.ndarray, wx: _Window, wy: _Window, reduce: Any) -> np.ndarray:
    """``reduce`` (np.max / np.min) of ``heights`` over each window, shape (len(wx), len(wy))."""
    along_y = reduce(sliding_window_view(heights, wy.width, axis=1), axis=-1)[:, wy.starts]
    return reduce(sliding_window_view(along_y, wx.width, axis=0), axis=-1)[wx.starts]


class _Window(NamedTuple):
    """Cells [start, start + width) along one heightmap axis, one start per candidate centre."""

    starts: np.ndarray
    width: int


class _Axis(NamedTuple):
    """One heightmap axis for one block: its candidate centres (the cell ``edges`` where its
    footprint fits on the table) and, per centre, the cells its footprint touches (``outer``),
    the cells it covers whole (``inner``) and its centre patch (``patch``)."""

    n_cells: int
    edges: np.ndarray
    outer: _Window
    inner: _Window
    patch: _Window

    @classmethod
    def of(cls, n_cells: int, half: float) -> _Axis:
        """The axis of ``n_cells`` for a block of half extent ``half`` (m). An axis of one cell (the
        2D depth) has one centre, 0, and its only cell is footprint and patch at once."""
        if n_cells == 1:
            one = _Window(np.zeros(1, dtype=int), 1)
            return cls(1, np.zeros(1, dtype=int), one, one, one)
        out = max(math.ceil(half / RESOLUTION - 1e-6), SUPPORT_PATCH // 2)  # cells each side
        whole = math.floor(half / RESOLUTION + 1e-6)
        edges = np.arange(out, n_cells - out + 1)
        return cls(n_cells, edges, _Window(edges - out, 2 * out), _Window(edges - whole, 2 * whole),
                   _Window(edges - SUPPORT_PATCH // 2, SUPPORT_PATCH))

    def cells(self, window: _Window, i: int) -> slice:
        """The cells of ``window`` for candidate centre ``i``."""
        return slice(int(window.starts[i]), int(window.starts[i]) + window.width)

    def centre(self, i: int) -> float:
        """Coordinate (m) of candidate centre ``i`` (the table is centred on 0)."""
        return 0.0 if self.n_cells == 1 else float(self.edges[i] - self.n_cells / 2) * RESOLUTION
