"""Pools of target structures for target stacking, each block with its orientation and position.

A target is an ordered tuple of blocks ``(orient, x, z)``: orientation (``LYING`` / ``STANDING``),
left column ``x`` and bottom row ``z`` (cells above the ground) relative to the structure's left
edge, and the grid column of that edge (``left``; None: centred). The order is the building order:
the env spawns the blocks in this order with these orientations. Every pool target is stable at
every prefix (tests/test_envs_targets.py checks it under the grid, pymunk and pybullet backends) and
buildable from the top with {left, right, down}: each block can drop straight down its columns onto
its final support (``buildable`` checks it).

Pools are versioned (``POOLS``): ``v0`` is the first set (centred targets, most of them the only
one of their spawn orientation sequence, so a goal-free policy could reach 0.60 / 0.67 / 0.60 on
2 / 3 / 4 blocks); ``v1`` (the default) places several targets on every orientation sequence and
off centre, so that the goal must be read: ``goalrl.envs.ceiling.goal_free_ceiling`` computes the
best success rate of any policy that does not see it (v1: 2 of 8, 2 of 11 and 2 of 13 targets: 0.25 / 0.18 / 0.15).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from goalrl.envs.blocks import (
    BLOCK_COLS,
    BLOCK_ROWS,
    LYING,
    ORIENT_NAMES,
    STANDING,
    Placement,
    paint,
)

L, S = LYING, STANDING
# (H, W) cells: the smallest grid every v0 pool fits with one free column each side (v1 targets
# reach the walls). A standing block spawned above another standing block would need 11 rows, so
# no target has one.
DEFAULT_GRID_SIZE = (8, 12)


@dataclass(frozen=True)
class Target:
    """A named target structure: blocks ``(orient, x, z)`` in building order."""

    name: str
    blocks: tuple[tuple[int, int, int], ...]
    left: int | None = None
    """grid column of the structure's left edge (None: centred horizontally)"""

    @property
    def n_blocks(self) -> int:
        return len(self.blocks)

    @property
    def orientations(self) -> tuple[int, ...]:
        """Orientation of each block in building order."""
        return tuple(b[0] for b in self.blocks)

    @property
    def width(self) -> int:
        """Columns spanned by the structure."""
        return max(x + BLOCK_COLS[o] for o, x, _ in self.blocks)

    def height(self, k: int | None = None) -> int:
        """Rows spanned by the first ``k`` blocks (all when None)."""
        blocks = self.blocks[:k] if k is not None else self.blocks
        return max((z + BLOCK_ROWS[o] for o, _, z in blocks), default=0)

    def rows_needed(self) -> int:
        """Grid rows to spawn every block with a free row below it over the structure built so far."""
        return max(self.height(k) + BLOCK_ROWS[o] + 1 for k, (o, _, _) in enumerate(self.blocks))

    def placements(self, grid_size: tuple[int, int]) -> list[Placement]:
        """Blocks as ``(orient, row, col)`` on a grid of ``grid_size`` (at ``left``, else centred)."""
        h, w = grid_size
        span = self.width + (self.left or 0)
        if self.rows_needed() > h or span > w:
            raise ValueError(
                f"target {self.name!r} needs a grid of at least {self.rows_needed()}x{span}, got {h}x{w}"
            )
        left = (w - self.width) // 2 if self.left is None else self.left
        return [(o, h - z - BLOCK_ROWS[o], left + x) for o, x, z in self.blocks]

    def grid(self, grid_size: tuple[int, int], k: int | None = None) -> np.ndarray:
        """Occupancy uint8 [H, W] of the first ``k`` blocks (all when None)."""
        return paint(self.placements(grid_size)[:k], grid_size)

    def describe(self) -> str:
        return ", ".join(f"{ORIENT_NAMES[o]}@({x},{z})" for o, x, z in self.blocks)


_V0: dict[int, tuple[Target, ...]] = {
    2: (
        Target("tower-2", ((L, 0, 0), (L, 0, 1))),
        Target("step-2", ((L, 0, 0), (L, 2, 1))),
        Target("post-on-slab", ((L, 0, 0), (S, 2, 1))),
        Target("slab-on-post", ((S, 2, 0), (L, 0, 5))),
        Target("two-slabs", ((L, 0, 0), (L, 5, 0))),
    ),
    3: (
        Target("tower-3", ((L, 0, 0), (L, 0, 1), (L, 0, 2))),
        Target("bridge-3", ((L, 0, 0), (L, 5, 0), (L, 3, 1))),
        Target("t-tower-3", ((S, 2, 0), (L, 0, 5), (L, 0, 6))),
        Target("stairs-3", ((L, 0, 0), (L, 1, 1), (L, 2, 2))),
        Target("flag-3", ((L, 0, 0), (L, 0, 1), (S, 2, 2))),
        Target("t-3", ((L, 0, 0), (S, 2, 1), (L, 0, 6))),
    ),
    4: (
        Target("tower-4", ((L, 0, 0), (L, 0, 1), (L, 0, 2), (L, 0, 3))),
        Target("pyramid-4", ((L, 0, 0), (L, 5, 0), (L, 3, 1), (L, 3, 2))),
        Target("flag-4", ((L, 0, 0), (L, 5, 0), (L, 3, 1), (S, 5, 2))),
        Target("t-4", ((L, 0, 0), (L, 5, 0), (S, 4, 1), (L, 2, 6))),
        Target("stairs-4", ((L, 0, 0), (L, 1, 1), (L, 2, 2), (L, 3, 3))),
    ),
    5: (
        Target("tower-5", tuple((L, 0, z) for z in range(5))),
        Target("bridge-tower-5", ((L, 0, 0), (L, 5, 0), (L, 3, 1), (L, 3, 2), (L, 3, 3))),
        Target("wall-5", ((L, 0, 0), (L, 5, 0), (L, 0, 1), (L, 5, 1), (L, 3, 2))),
    ),
    6: (
        Target("tower-6", tuple((L, 0, z) for z in range(6))),
        Target("bridge-tower-6", ((L, 0, 0), (L, 5, 0)) + tuple((L, 3, z) for z in range(1, 5))),
        Target("wall-6", ((L, 0, 0), (L, 5, 0), (L, 0, 1), (L, 5, 1), (L, 3, 2), (L, 3, 3))),
    ),
}


# v1: every orientation sequence has several targets, off centre at columns chosen so that the
# best goal-free plan builds 2 targets of each pool (goalrl.envs.ceiling); 5 and 6 blocks keep the
# v0 targets.
_V1: dict[int, tuple[Target, ...]] = {
    2: (
        Target("tower-2-left", ((L, 0, 0), (L, 0, 1)), left=0),
        Target("tower-2-right", ((L, 0, 0), (L, 0, 1)), left=7),
        Target("step-2", ((L, 0, 0), (L, 2, 1)), left=2),
        Target("two-slabs", ((L, 0, 0), (L, 5, 0)), left=1),
        Target("post-on-slab-left", ((L, 0, 0), (S, 1, 1)), left=3),
        Target("post-on-slab-right", ((L, 0, 0), (S, 3, 1)), left=5),
        Target("slab-on-post-left", ((S, 2, 0), (L, 0, 5)), left=0),
        Target("slab-on-post-right", ((S, 2, 0), (L, 0, 5)), left=7),
    ),
    3: (
        Target("tower-3-left", ((L, 0, 0), (L, 0, 1), (L, 0, 2)), left=0),
        Target("tower-3-right", ((L, 0, 0), (L, 0, 1), (L, 0, 2)), left=7),
        Target("stairs-3", ((L, 0, 0), (L, 1, 1), (L, 2, 2)), left=2),
        Target("bridge-3", ((L, 0, 0), (L, 5, 0), (L, 3, 1)), left=1),
        Target("flag-3-left", ((L, 0, 0), (L, 0, 1), (S, 0, 2)), left=3),
        Target("flag-3-right", ((L, 0, 0), (L, 0, 1), (S, 4, 2)), left=3),
        Target("t-3", ((L, 0, 0), (S, 2, 1), (L, 0, 6)), left=4),
        Target("t-3-offset", ((L, 0, 0), (S, 3, 1), (L, 1, 6)), left=5),
        Target("t-tower-3-left", ((S, 2, 0), (L, 0, 5), (L, 0, 6)), left=0),
        Target("t-tower-3-right", ((S, 2, 0), (L, 0, 5), (L, 0, 6)), left=7),
        Target("post-and-slab-3", ((S, 0, 0), (L, 2, 0), (L, 2, 1)), left=1),
    ),
    4: (
        Target("tower-4-left", tuple((L, 0, z) for z in range(4)), left=0),
        Target("tower-4-right", tuple((L, 0, z) for z in range(4)), left=7),
        Target("pyramid-4", ((L, 0, 0), (L, 5, 0), (L, 3, 1), (L, 3, 2)), left=1),
        Target("stairs-4", ((L, 0, 0), (L, 1, 1), (L, 2, 2), (L, 3, 3)), left=2),
        Target("stairs-4-down", ((L, 3, 0), (L, 2, 1), (L, 1, 2), (L, 0, 3)), left=0),
        Target("wall-4", ((L, 0, 0), (L, 5, 0), (L, 0, 1), (L, 5, 1)), left=1),
        Target("flag-4-left", ((L, 0, 0), (L, 5, 0), (L, 3, 1), (S, 3, 2)), left=2),
        Target("flag-4-right", ((L, 0, 0), (L, 5, 0), (L, 3, 1), (S, 7, 2)), left=2),
        Target("t-4", ((L, 0, 0), (L, 5, 0), (S, 4, 1), (L, 2, 6)), left=0),
        Target("t-4-offset", ((L, 0, 0), (L, 5, 0), (S, 5, 1), (L, 3, 6)), left=1),
        Target("tower-4-middle", tuple((L, 0, z) for z in range(4)), left=3),
        Target("step-tower-4", ((L, 0, 0), (L, 2, 1), (L, 2, 2), (L, 2, 3)), left=4),
        Target("double-step-4", ((L, 0, 0), (L, 5, 0), (L, 1, 1), (L, 6, 1)), left=0),
    ),
    5: _V0[5],
    6: _V0[6],
}

POOLS: dict[str, dict[int, tuple[Target, ...]]] = {"v0": _V0, "v1": _V1}
DEFAULT_POOL = "v1"
TARGET_POOLS = POOLS[DEFAULT_POOL]  # the default pools by block count


def target_pool(n_blocks: int, pool: str = DEFAULT_POOL) -> tuple[Target, ...]:
    """The targets of pool version ``pool`` for ``n_blocks``; ValueError naming the choices."""
    if pool not in POOLS:
        raise ValueError(f"unknown target pool {pool!r}; choose one of {', '.join(sorted(POOLS))}")
    if n_blocks not in POOLS[pool]:
        sizes = ", ".join(str(k) for k in sorted(POOLS[pool]))
        raise ValueError(f"no target pool for n_blocks={n_blocks}; choose one of {sizes}")
    return POOLS[pool][n_blocks]


def select_targets(pool: tuple[Target, ...], names: Sequence[str] | None) -> tuple[Target, ...]:
    """The targets of ``pool`` named in ``names`` (all when None); ValueError on an unknown name."""
    if names is None:
        return pool
    by_name = {t.name: t for t in pool}
    unknown = [n for n in names if n not in by_name]
    if unknown or not names:
        raise ValueError(f"unknown target {unknown[0] if unknown else None!r}; choose from {', '.join(by_name)}")
    return tuple(by_name[n] for n in names)


def buildable(target: Target, grid_size: tuple[int, int] = DEFAULT_GRID_SIZE) -> bool:
    """True when every block can drop straight down from the top onto its final position."""
    h, w = grid_size
    placements = target.placements(grid_size)
    for k, (orient, row, col) in enumerate(placements):
        grid = paint(placements[:k], grid_size)
        cols = slice(col, col + BLOCK_COLS[orient])
        bottom = row + BLOCK_ROWS[orient]
        if grid[:bottom, cols].any():  # something in the way of the drop
            return False
        if bottom < h and not grid[bottom, cols].any():  # nothing to land on
            return False
    return True
