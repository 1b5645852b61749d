"""Targets never seen in training (ours, beyond the paper): seeded random structures, split by hash.

The paper trains and tests target stacking on one small pool, so a score on it cannot tell a
policy that builds what it is shown from one that has memorised a few structures. Here a seeded
generator draws standing, buildable n-block structures and splits them into a train and a
held-out set by a hash of the structure's shape (``canonical_shape``: its occupied cells up to a
sideways shift and a left-right mirror), so no held-out shape is ever a training shape, wherever
it stands, whichever way it faces, whatever its building order.

A structure is drawn block by block: an orientation (lying with probability ``P_LYING``) and a
column uniform over the grid; the block drops straight down from the top to its first contact (the
env releases a block at its first vertical contact), and the draw is kept when every prefix stands
(the analytic ``grid`` backend), the grid can spawn every block above the part built so far
(``Target.rows_needed``) and the structure is new. It is a ``Target`` with ``left`` = its left-most
column, so targets are not centred. Split (``split_by``, ``SPLIT_BY``): the first byte of a sha256
below ``HELD_OUT_SHARE`` x 256 is held out; ``"shape"`` (the default, env v1) hashes the
``canonical_shape``, ``"grid"`` (env v0, kept for the results made with it) the absolute grid, so
a v0 held-out structure is mostly a training structure shifted or mirrored (127 of 130 at 3
blocks, 113 of 152 at 4).

The env is ``stacking-unseen`` (registered in ``goalrl.envs.registry.ENVS``; Gymnasium ids
``goalrl/TargetStackingUnseen-v1`` and ``-v0``): the stacking env on ``random_pool(n_blocks,
split, split_by=split_by)``; ``TrainConfig(env="stacking-unseen", extra={"split": "train"})``
trains on the train set (``extra["split_by"]``: "shape" by default, "grid" for v0), and the same
policy rolled with ``split="test"`` meets only held-out structures
(``recipes/target_stacking_unseen.py``).
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from goalrl.envs.blocks import BLOCK_COLS, BLOCK_ROWS, LYING, STANDING, Placement, paint, scene_of
from goalrl.envs.stacking import TargetStackingEnv
from goalrl.envs.targets import DEFAULT_GRID_SIZE, Target

P_LYING = 0.7  # probability of a lying block (standing ones fit only low in the 8-row grid)
HELD_OUT_SHARE = 0.2  # of the distinct structures
STRUCTURES = {2: 150, 3: 600, 4: 800}  # distinct structures drawn per block count (default)
MAX_DRAWS_PER_STRUCTURE = 50  # draws at most per structure kept, before giving up
SPLITS = ("train", "test")
SPLIT_BY = {"shape": "v1", "grid": "v0"}  # what the split hashes -> the env version it defines
DEFAULT_SPLIT_BY = "shape"
DEFAULT_SEED = 0

Shape = tuple[tuple[int, int], ...]
"""a structure's occupied cells ``(x, z)``: column from its left edge, row from the floor"""

__all__ = ["DEFAULT_SPLIT_BY", "HELD_OUT_SHARE", "SPLITS", "SPLIT_BY", "Shape",
           "UnseenTargetStackingEnv", "canonical_shape", "check_split_by", "goal_free_bound",
           "make_unseen_env", "random_pool", "random_structures", "split_of", "split_of_grid",
           "split_of_shape"]


def canonical_shape(target: Target) -> Shape:
    """The structure's occupied cells, sorted, up to a sideways shift and a left-right mirror.

    Cells are ``(x, z)`` with x from the left-most occupied column and z from the floor; of the
    cells and their mirror image the smaller sorted tuple. ``left``, the building order and which
    blocks cover the cells do not change it, so equal block sets (up to shift and mirror) give
    equal shapes."""
    left = min(x for _, x, _ in target.blocks)
    cells = [(x - left + dx, z + dz) for o, x, z in target.blocks
             for dx in range(BLOCK_COLS[o]) for dz in range(BLOCK_ROWS[o])]
    right = max(x for x, _ in cells)
    return min(tuple(sorted(cells)), tuple(sorted((right - x, z) for x, z in cells)))


def split_of_shape(target: Target) -> str:
    """``"test"`` (held out) or ``"train"``, from sha256 of the bytes of ``canonical_shape``: every
    shifted or mirrored copy of a shape, in any building order, is on the same side (env v1)."""
    shape = bytes(v for cell in canonical_shape(target) for v in cell)
    return _side(hashlib.sha256(shape).digest()[0])


def split_of_grid(grid: np.ndarray) -> str:
    """``"test"`` (held out) or ``"train"``, from sha256 of the structure's uint8 occupancy grid
    (env v0: the same shape shifted or mirrored can be on either side)."""
    return _side(hashlib.sha256(np.ascontiguousarray(grid, dtype=np.uint8).tobytes()).digest()[0])


def split_of(target: Target, split_by: str = DEFAULT_SPLIT_BY) -> str:
    """The side of ``target`` under ``split_by``: ``"shape"`` (``split_of_shape``) or ``"grid"``
    (``split_of_grid`` of its grid on the default grid)."""
    if check_split_by(split_by) == "shape":
        return split_of_shape(target)
    return split_of_grid(target.grid(DEFAULT_GRID_SIZE))


def check_split_by(split_by: str) -> str:
    """Return ``split_by`` when it is one of ``SPLIT_BY``; ValueError naming the choices otherwise."""
    if split_by not in SPLIT_BY:
        raise ValueError(f"unknown split_by {split_by!r}; choose one of {', '.join(SPLIT_BY)}")
    return split_by


def _side(first_byte: int) -> str:
    return "test" if first_byte < HELD_OUT_SHARE * 256 else "train"


@functools.lru_cache(maxsize=16)
def random_structures(n_blocks: int, count: int, seed: int = DEFAULT_SEED,
                      grid_size: tuple[int, int] = DEFAULT_GRID_SIZE) -> tuple[Target, ...]:
    """``count`` distinct standing, buildable structures of ``n_blocks`` blocks (seeded, cached)."""
    from goalrl.backends import make_backend

    if n_blocks < 1 or count < 1:
        raise ValueError(f"need n_blocks >= 1 and count >= 1, got {n_blocks} and {count}")
    rng = np.random.default_rng([seed, n_blocks, count])
    backend, seen, out = make_backend("grid"), set(), []
    for _ in range(count * MAX_DRAWS_PER_STRUCTURE):
        placements = _draw(n_blocks, rng, grid_size)
        if placements is None:
            continue
        grid = paint(placements, grid_size)
        key = grid.tobytes() + bytes(p[0] for p in placements)
        if key in seen:
            continue
        seen.add(key)
        target = _target(placements, grid, grid_size)
        if target.rows_needed() > grid_size[0] or not _stands(placements, grid_size, backend):
            continue
        out.append(target)
        if len(out) == count:
            return tuple(out)
    raise ValueError(f"only {len(out)} distinct {n_blocks}-block structures in "
                     f"{count * MAX_DRAWS_PER_STRUCTURE} draws; ask for fewer than {count}")


def random_pool(n_blocks: int, split: str, seed: int = DEFAULT_SEED, count: int | None = None,
                split_by: str = DEFAULT_SPLIT_BY) -> tuple[Target, ...]:
    """The ``split`` ("train" | "test") targets of the seeded random structures of ``n_blocks``,
    split by ``split_by`` ("shape" | "grid", ``split_of``)."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose train or test")
    check_split_by(split_by)
    if count is None and n_blocks not in STRUCTURES:
        raise ValueError(f"no default structure count for {n_blocks} blocks; choose one of "
                         f"{', '.join(map(str, STRUCTURES))} or pass count")
    structures = random_structures(n_blocks, count or STRUCTURES[n_blocks], seed)
    return tuple(t for t in structures if split_of(t, split_by) == split)


def goal_free_bound(pool: Sequence[Target]) -> float:
    """An upper bound on a goal-free policy's success rate over ``pool``.

    A goal-free policy's placements depend only on the orientations spawned so far
    (``goalrl.envs.ceiling``), so for each orientation sequence it builds one structure: at most
    one target per distinct sequence. The exhaustive ``goal_free_ceiling`` is exact but searches
    far too many plans for pools of hundreds of targets.
    """
    return len({t.orientations for t in pool}) / len(pool)


def _draw(n_blocks: int, rng: np.random.Generator,
          grid_size: tuple[int, int]) -> list[Placement] | None:
    """Drop ``n_blocks`` blocks at random columns; None when one does not fit."""
    h, w = grid_size
    placements: list[Placement] = []
    for _ in range(n_blocks):
        orient = LYING if rng.random() < P_LYING else STANDING
        col = int(rng.integers(0, w - BLOCK_COLS[orient] + 1))
        grid = paint(placements, grid_size)
        filled = np.nonzero(grid[:, col:col + BLOCK_COLS[orient]].any(axis=1))[0]
        below = int(filled.min()) if filled.size else h
        row = below - BLOCK_ROWS[orient]
        if row < 0:
            return None
        placements.append((orient, row, col))
    return placements


def _stands(placements: list[Placement], grid_size: tuple[int, int], backend: Any) -> bool:
    """Every prefix stands (the analytic check of ``backend``)."""
    for k in range(1, len(placements) + 1):
        if not backend.check_stability(scene_of(placements[:k], grid_size)).stable:
            return False
    return True


def _target(placements: list[Placement], grid: np.ndarray, grid_size: tuple[int, int]) -> Target:
    h = grid_size[0]
    left = min(col for _, _, col in placements)
    blocks = tuple((o, col - left, h - row - BLOCK_ROWS[o]) for o, row, col in placements)
    digest = hashlib.sha256(grid.tobytes() + bytes(o for o, _, _ in blocks)).hexdigest()[:10]
    return Target(f"r{len(blocks)}-{digest}", blocks, left=left)


class UnseenTargetStackingEnv(TargetStackingEnv):
    """The stacking env whose targets are ``random_pool(n_blocks, split, target_seed,
    split_by=split_by)``.

    Registered as ``stacking-unseen`` (factory ``make_unseen_env``, which reads ``split``,
    ``split_by`` and ``target_seed`` from ``TrainConfig.extra``); Gymnasium ids
    ``goalrl/TargetStackingUnseen-v1`` (``split_by="shape"``) and ``-v0`` (``split_by="grid"``).

    ## Description

    Ours, beyond the paper: ``TargetStackingEnv`` (its rules, events and rewards unchanged) on the
    seeded random structures of this module instead of a versioned pool. Structures are standing
    and buildable at every prefix; a hash of each structure's shape (``canonical_shape``: its
    cells up to a sideways shift and a mirror) puts about 20 % of them in the held-out ``"test"``
    split, so a policy trained on ``split="train"`` and rolled on ``split="test"`` meets only
    shapes it never trained on, at any column, facing either way. Targets sit at their own
    left-most column (not centred). ``pool_version`` is ``"random-<split_by>-<split>"``.

    ## Action Space

    As ``TargetStackingEnv``: ``Categorical(3)``, int64 [N]: 0 left, 1 right, 2 down.

    ## Observation Space

    As ``TargetStackingEnv`` (same keys, shapes and dtypes): ``observation``, ``achieved_goal``,
    ``desired_goal``, ``outcome`` uint8 [N, 8, 12] by default; ``overlap_ratio`` float32 [N, 1];
    ``is_success``, ``collision``, ``collapse``, ``done``, ``terminated``, ``truncated`` bool
    [N, 1]; ``episode_steps``, ``blocks_placed``, ``target_index`` int64 [N, 1], the last an index
    into this env's ``pool``; ``next/reward`` float32 [N, 1].

    ## Rewards

    As ``TargetStackingEnv``: ``reward=`` "sparse" (default), "overlap", "distance" or "placement".

    ## Starting State

    As ``TargetStackingEnv``, with the target drawn uniformly from the split's structures (seed 0,
    2 / 3 / 4 blocks: 117 / 488 / 649 train and 33 / 112 / 151 held-out structures by shape;
    115 / 470 / 648 and 35 / 130 / 152 by grid).

    ## Episode End

    As ``TargetStackingEnv``: terminated on collision, collapse or after the last block; truncated
    after ``max_steps`` (default ``n_blocks * (H + W)``).

    ## Arguments

    ``UnseenTargetStackingEnv(*, n_blocks=3, split="train", split_by="shape", target_seed=0,
    **kwargs)``

    * ``n_blocks``: 2, 3 or 4 (the block counts with a default structure count, ``STRUCTURES``).
    * ``split``: "train" or "test" (held out); anything else raises ``ValueError``.
    * ``split_by``: what the split hashes: "shape" (v1, the default) or "grid" (v0); anything else
      raises ``ValueError``.
    * ``target_seed``: seed of the structure draw (``random_structures``), not of the episodes.
    * ``kwargs``: the other ``TargetStackingEnv`` keywords (``backend``, ``reward``,
      ``batch_size``, ``max_steps``, ``seed``, ...); ``pool_targets`` is set here.

    ## Version History

    * v1 (issue 35): **the targets changed**: the split hashes the structure's
      ``canonical_shape`` (``split_by="shape"``, the default), so no held-out shape is a training
      shape shifted sideways or mirrored; the structures drawn are the same, their sides are not.
      ``pool_version`` names the split (``"random-shape-test"``).
    * v0 (01803b1; the grid split, ``split_by="grid"``): the split hashed the absolute grid, so
      127 of the 130 held-out 3-block structures and 113 of the 152 4-block ones were a training
      structure shifted or mirrored. Kept for the results files made with it (their replays pass
      ``--split-by grid``). In v0: registered in ``goalrl.envs.registry`` as the stacking spec on
      this factory, the pool passed as ``pool_targets`` (48527a5); first version registered on
      import of this module (01803b1).
    """

    def __init__(self, *, n_blocks: int = 3, split: str = "train",
                 split_by: str = DEFAULT_SPLIT_BY, target_seed: int = DEFAULT_SEED,
                 **kwargs: Any) -> None:
        pool = random_pool(n_blocks, split, target_seed, split_by=split_by)  # checks both first
        super().__init__(n_blocks=n_blocks, pool_targets=pool, **kwargs)
        self.pool_version, self.split = f"random-{split_by}-{split}", split
        self.split_by = split_by


def make_unseen_env(*, extra: dict[str, Any] | None = None, **kwargs: Any) -> UnseenTargetStackingEnv:
    """The registered factory: ``extra["split"]`` (default train), ``extra["split_by"]`` (default
    shape) and ``extra["target_seed"]`` (default 0) from the ``TrainConfig``; every other keyword
    goes to the stacking env."""
    extra = extra or {}
    return UnseenTargetStackingEnv(split=extra.get("split", "train"),
                                   split_by=extra.get("split_by", DEFAULT_SPLIT_BY),
                                   target_seed=int(extra.get("target_seed", DEFAULT_SEED)), **kwargs)
