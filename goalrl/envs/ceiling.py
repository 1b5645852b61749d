"""The goal-free ceiling of a target pool: the best success rate of a policy that never sees the goal.

A goal-free policy (DQN: Q(s, a)) sees the scene: the blocks it has placed and the moving block,
so the orientation of every block spawned so far and its spawn column, and nothing else. The
target is drawn uniformly from the pool, independently of the spawn columns. Whatever such a policy
does with block k can depend only on the orientations o_1..o_k of the blocks spawned so far (its
own earlier placements follow from them, the spawn columns carry no information about the target,
and mixing policies never beats the best of them). So the best goal-free policy is a *placement
plan*: one resting place for block k per orientation prefix o_1..o_k, and its success rate is

    ceiling = (1 / |pool|) * max over plans of #{targets the plan builds},

a target counting when the plan's placements for its orientation sequence come to rest without
collapsing (every prefix stands) and make exactly its grid (in any building order). The maximum is
taken by ``goal_free_successes``: depth first over the orientation prefixes, for every next
orientation separately the best resting place of that block among those that keep at least one
target within reach (its cells inside the target, disjoint from the blocks placed).

A resting place is reachable when a block spawned in the top rows can get there with {left, right,
down} moves that never collide and never touch down earlier (the env releases a block at its first
vertical contact); ``spawn="any"`` asks it of some spawn column (an upper bound), ``spawn="every"``
of every one (a lower bound); the two agree on every pool (tests/test_envs_targets.py), so the
ceiling is exact there.

The ceiling bounds the per-episode success probability. The paper's SR (successes / finished
episodes of a test epoch of fixed length) weights short episodes more, so a measured SR can sit a
little off it.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy as np

from goalrl.backends import Backend, make_backend
from goalrl.envs.blocks import BLOCK_COLS, BLOCK_ROWS, Placement, block_cells, paint, scene_of
from goalrl.envs.targets import DEFAULT_GRID_SIZE, Target

SPAWN_MODES = ("any", "every")


def resting_places(orient: int, background: np.ndarray, spawn: str = "any") -> set[tuple[int, int]]:
    """(row, col) where a block of ``orient`` spawned at row 0 can come to rest on ``background``.

    ``spawn="any"``: reachable from some free spawn column; ``"every"``: from every spawn column
    (empty when one of them is blocked: that spawn is a collision).
    """
    if spawn not in SPAWN_MODES:
        raise ValueError(f"unknown spawn mode {spawn!r}; choose one of {', '.join(SPAWN_MODES)}")
    h, w = background.shape
    rows, cols = BLOCK_ROWS[orient], BLOCK_COLS[orient]

    def free(r: int, c: int) -> bool:
        return c >= 0 and c + cols <= w and r + rows <= h and not background[r:r + rows, c:c + cols].any()

    def rests(r: int, c: int) -> bool:
        return r + rows == h or bool(background[r + rows, c:c + cols].any())

    per_spawn: list[set[tuple[int, int]]] = []
    for c0 in range(w - cols + 1):
        if not free(0, c0):
            per_spawn.append(set())
            continue
        seen, stack = {(0, c0)}, [(0, c0)]
        rest: set[tuple[int, int]] = set()
        while stack:
            r, c = stack.pop()
            for nxt in ((r, c - 1), (r, c + 1), (r + 1, c)):
                if nxt in seen or not free(*nxt):
                    continue
                seen.add(nxt)
                (rest.add if rests(*nxt) else stack.append)(nxt)
        per_spawn.append(rest)
    if spawn == "any":
        return set().union(*per_spawn)
    return set.intersection(*per_spawn) if per_spawn else set()


def goal_free_successes(
    targets: Sequence[Target], grid_size: tuple[int, int] = DEFAULT_GRID_SIZE,
    backend: str | Backend = "grid", spawn: str = "any",
) -> int:
    """The most targets of ``targets`` one goal-free placement plan builds (see the module doc)."""
    engine = make_backend(backend) if isinstance(backend, str) else backend
    grids = {t.name: t.grid(grid_size).astype(bool) for t in targets}
    orients = {t.name: t.orientations for t in targets}
    if len(grids) != len(targets):
        raise ValueError("target names must be unique")

    @cache
    def stands(placed: frozenset[Placement]) -> bool:
        return bool(engine.check_stability(scene_of(sorted(placed), grid_size)).stable)

    @cache
    def best(placed: frozenset[Placement], alive: tuple[str, ...]) -> int:
        k = len(placed)
        if not alive or k == len(orients[alive[0]]):
            return len(alive)  # alive targets contain the placed cells and have as many: equal
        background = paint(placed, grid_size)
        total = 0
        for orient in sorted({orients[n][k] for n in alive}):
            group = [n for n in alive if orients[n][k] == orient]
            options = [0]
            for r, c in resting_places(orient, background, spawn):
                cells = tuple(zip(*block_cells(orient, r, c), strict=True))
                inside = tuple(n for n in group if grids[n][cells].all())
                step = placed | {(orient, r, c)}
                if inside and stands(step):
                    options.append(best(step, inside))
            total += max(options)
        return total

    try:
        return best(frozenset(), tuple(sorted(grids)))
    finally:
        if isinstance(backend, str):
            engine.close()


def goal_free_ceiling(
    targets: Sequence[Target], grid_size: tuple[int, int] = DEFAULT_GRID_SIZE,
    backend: str | Backend = "grid", spawn: str = "any",
) -> float:
    """The best success rate of a goal-free policy on ``targets`` drawn uniformly (module doc)."""
    if not targets:
        raise ValueError("an empty pool has no ceiling")
    return goal_free_successes(targets, grid_size, backend, spawn) / len(targets)
