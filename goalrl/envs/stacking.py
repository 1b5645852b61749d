"""Target stacking (the paper's "Target Stacking Environment"), N episodes stepped at once in torch.

Per episode a target is drawn from the pool (version ``pool``) for ``n_blocks``; its blocks are spawned one at a time,
with the target's orientation, in the top rows at a random column. Actions move the block one cell
left, right or down. The paper's detection on two maps: the *background* (placed blocks) and the
*foreground* (the moving block). A move whose incoming foreground leaves the grid or overlaps the
background is a collision: the block stays, the episode ends. A move after which a cell right below
the block is occupied (or the block is on the ground) is a vertical contact: the block is released
and the structure's stability is asked of the physics backend (cached by structure). A collapse
ends the episode (the released block is not added: achieved goals are always standing structures);
after the last block the episode ends, successful iff the placed structure equals the target.

Rewards per event (docs/envs.md has the table): shaping compares the state before the step with
``outcome``, the scene as the action left it before the env spawns the next block, so a spawn is
never scored; a step that fails (collision, a spawn onto the structure, collapse) scores 0 in every
reward, so a collapse never earns a shaping bonus.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Composite, Unbounded

from goalrl.backends import Backend
from goalrl.envs import rewards
from goalrl.envs.blocks import BLOCK_COLS, BLOCK_LENGTH_CELLS, BLOCK_ROWS
from goalrl.envs.drawing import render_grid
from goalrl.envs.goal_env import GoalEnvBase, count_spec, flag_spec, grid_spec
from goalrl.envs.registry import check_env_reward
from goalrl.envs.stability import CacheStats, StabilityCache
from goalrl.envs.targets import DEFAULT_GRID_SIZE, DEFAULT_POOL, Target, select_targets, target_pool

LEFT, RIGHT, DOWN = 0, 1, 2
_K = torch.arange(BLOCK_LENGTH_CELLS)
_ZERO = torch.zeros(BLOCK_LENGTH_CELLS, dtype=torch.int64)
CELL_ROWS = torch.stack([_ZERO, _K])  # [orient, 5]: row offsets of the block's cells
CELL_COLS = torch.stack([_K, _ZERO])  # [orient, 5]: column offsets of the block's cells
BLOCK_H = torch.tensor(BLOCK_ROWS)
BLOCK_W = torch.tensor(BLOCK_COLS)
EVENT_KEYS = ("is_success", "collision", "collapse")
PACK_BITS = 3
PACK = 1 << PACK_BITS  # > cells of a block: packs (distance, in-target) sums into one int64


def _expand_cells(mask: torch.Tensor) -> torch.Tensor:
    """uint8 [N, 5]: ``mask`` bool [N] repeated over a block's cells (a scatter_add_ source)."""
    return mask.to(torch.uint8).unsqueeze(1).expand(-1, BLOCK_LENGTH_CELLS)


def _copy_rows(dst: torch.Tensor, rows: torch.Tensor, src: torch.Tensor, inplace: bool = False) -> torch.Tensor:
    """``dst.index_copy(0, rows, src)`` of uint8 grids [N, C] (``index_copy_`` when ``inplace``),
    moving rows as int64 words where C allows (several times faster than byte by byte)."""
    if dst.shape[1] % 8 == 0:
        words = dst.view(torch.int64)
        out = (words.index_copy_ if inplace else words.index_copy)(0, rows, src.view(torch.int64))
        return out.view(torch.uint8)
    return (dst.index_copy_ if inplace else dst.index_copy)(0, rows, src)


class TargetStackingEnv(GoalEnvBase):
    """Batched target stacking on a grid map; stability by ``backend`` on every release.

    Registered as ``stacking``; the Gymnasium ids ``goalrl/TargetStacking-v1`` / ``-v0`` run one
    copy (``goalrl.envs.gym``).

    ## Description

    The paper's "Target Stacking Environment": rebuild a target structure block by block. Each
    episode draws a target from the pool for ``n_blocks`` (``goalrl.envs.targets.POOLS``, version
    ``pool``); its blocks are spawned one at a time, with the target's orientations, in the top
    rows at a random column, and the agent moves each one until it is placed. One grid cell is one
    block height: a block is 5 x 1 cells lying or 1 x 5 standing (l:w:h = 5:2:1 in 3D, the
    orthographic front view keeps l:h = 5:1). As in the paper ("Collision and Stability
    Detection") the env keeps a *background* map (placed blocks) and a *foreground* map (the moving
    block); the state is their sum. A move whose incoming foreground leaves the grid or overlaps
    the background is a *collision*: the block stays and the episode ends. A move after which a
    cell right below the block is occupied, or the block is on the ground, is a vertical contact:
    the block is *released* and the physics ``backend`` judges the structure's stability (cached by
    structure, ``cache_stats``). A *collapse* ends the episode and the released block is not added
    (achieved goals are always standing structures). Otherwise the next block is spawned; after the
    last one the episode ends, successful iff the placed structure equals the target. The moving
    block itself moves without physics, as in the paper. ``batch_size=[N]`` episodes are stepped at
    once with torch ops (CPU); finished envs are reset through TorchRL's ``"_reset"`` mask.

    ## Action Space

    ``Categorical(3)``, int64 [N]: 0 left, 1 right, 2 down, one cell each (the paper's
    {left, right, down}). A value out of range raises ``ValueError: invalid action 3; choose one
    of 0=left, 1=right, 2=down``; a float tensor raises ``ValueError`` too.

    ## Observation Space

    A TensorDict with batch size [N] ((H, W) = ``grid_size``, default (8, 12); ``next/...`` after
    a step):

    | key | shape, dtype | meaning |
    |---|---|---|
    | ``observation`` | [N, H, W] uint8 (``Binary``) | state: placed blocks + the moving block |
    | ``achieved_goal`` | [N, H, W] uint8 | the same tensor (never write to either in place) |
    | ``desired_goal`` | [N, H, W] uint8 | the episode's target grid |
    | ``outcome`` | [N, H, W] uint8 | the scene as the action left it, before the env spawns the next block (equals the state except on a release that spawns one; the shaped rewards read it) |
    | ``overlap_ratio`` | [N, 1] float32 | target cells the state covers / target cells (the paper's OR) |
    | ``is_success`` | [N, 1] bool | the last block stands and the structure equals the target |
    | ``collision``, ``collapse`` | [N, 1] bool | this step's failure events |
    | ``episode_steps``, ``blocks_placed`` | [N, 1] int64 | steps taken, blocks standing |
    | ``target_index`` | [N, 1] int64 | the target's index into ``env.pool`` |
    | ``done``, ``terminated``, ``truncated`` | [N, 1] bool | the done spec |
    | ``next/reward`` | [N, 1] float32 | the reward spec (``Unbounded``) |

    ``goal_image(i, cell_px=16)`` renders env i's target as an orthographic RGB image, uint8
    [H * cell_px + ground band, W * cell_px, 3]; ``expert_action()`` is the scripted planner.

    ## Rewards

    ``reward`` names one of ``goalrl.envs.registry.REWARDS``; Δ is the change from the state before
    the step to ``outcome`` (so a spawn is never scored), and every reward is 0 on a failed step
    (a collision, a spawn onto the structure, a collapse). docs/envs.md has the table per event.

    * ``"sparse"`` (default, the paper's): 1 when the next state reproduces the target, else 0.
    * ``"overlap"`` (the paper's OR shaping): sparse + sign(Δ overlap ratio).
    * ``"distance"`` (the paper's DT shaping): sparse - sign(Δ d), d the sum of the target's
      Manhattan distance transform over the occupied cells.
    * ``"placement"`` (ours): sparse + 1 when a released block comes to rest with all its cells in
      the target, -1 when it rests with a cell outside, 0 on other steps. Release events are not in
      the grids, so ``compute_reward`` and HER reject it.

    The first three equal ``goalrl.envs.rewards.compute_reward(name, achieved, next_achieved,
    desired, outcome=next outcome, failed=collision | collapse)`` exactly.

    ## Starting State

    Empty background; a target drawn uniformly from the pool (``target_index``); its first block,
    in the target's first orientation, at row 0 and a uniformly random column over the
    ``W - block width + 1`` that fit; ``episode_steps`` and ``blocks_placed`` 0.

    ## Episode End

    Terminated on a collision (including a next block spawned onto the structure), on a collapse,
    or when the last block stands (``is_success`` iff the structure equals the target). Truncated
    when ``episode_steps`` reaches ``max_steps`` (default ``n_blocks * (H + W)``: 40 / 60 / 80 steps
    for 2 / 3 / 4 blocks on the 8 x 12 grid; the paper gives no limit, but without one a greedy
    policy sliding a block to and fro in the air would hold a test env for ever).

    ## Arguments

    ``TargetStackingEnv(n_blocks=2, backend="grid", reward="sparse", batch_size=(1,),
    grid_size=(8, 12), max_steps=None, seed=None, cache=True, check_kwargs=None, targets=None,
    pool="v1", pool_targets=None)``

    * ``n_blocks``: blocks per target; a pool exists for 2, 3, 4, 5 and 6.
    * ``backend``: "grid" (analytic), "pymunk" or "pybullet", or a Backend instance.
    * ``reward``: "sparse", "overlap", "distance" or "placement" (see Rewards).
    * ``batch_size``: ``[N]`` (or an int), N >= 1.
    * ``grid_size``: (H, W) cells; default ``DEFAULT_GRID_SIZE`` = (8, 12), which fits every pool.
    * ``max_steps``: time limit (truncation), >= 1; default ``n_blocks * (H + W)``.
    * ``seed``: seed of the env's generator (fresh entropy when None).
    * ``cache``: cache stability by structure (False: ask the backend on every release).
    * ``check_kwargs``: passed to ``check_stability`` (seconds, hz, tau, early_exit).
    * ``targets``: names of the pool targets to draw from (default: the whole pool).
    * ``pool``: target pool version (``goalrl.envs.targets.POOLS``): "v1" (default) or "v0".
    * ``pool_targets``: the targets themselves (a custom pool, e.g. ``goalrl.envs.random_targets``);
      replaces the versioned pool.

    Errors name the choices, e.g. ``unknown reward 'x'; choose one of distance, overlap,
    placement, sparse``.

    ## Version History

    The versions are those of the Gymnasium ids (``goalrl.envs.gym``, docs/envs.md):

    * v1 (18cff9b, issue 17): the v1 pools (several targets per spawn orientation sequence, off
      centre; goal-free ceiling 0.25 / 0.18 / 0.15 for 2 / 3 / 4 blocks), the default. In both ids:
      rewards per event (shaping compares with ``outcome``, a failed step scores 0) and the new
      ``outcome`` entry; ``sparse`` unchanged.
    * Options and speed-ups that kept the episodes: ``reward="placement"`` (996123f); sorted
      choices in error messages (5071fb8); faster steps with the same bytes (aef6bf4, 57d4355,
      13068ff); ``pool_targets`` (48527a5).
    * v0 (0e67e71, the first registered id; the batched env itself from beef742): the v0 pools
      (``pool="v0"``), rewards sparse / overlap / distance.
    """

    _action_names = ("left", "right", "down")

    def __init__(
        self,
        n_blocks: int = 2,
        backend: str | Backend = "grid",
        reward: str = "sparse",
        batch_size: int | Sequence[int] | torch.Size = (1,),
        grid_size: tuple[int, int] = DEFAULT_GRID_SIZE,
        max_steps: int | None = None,
        seed: int | None = None,
        cache: bool = True,
        check_kwargs: dict[str, Any] | None = None,
        targets: Sequence[str] | None = None,
        pool: str = DEFAULT_POOL,
        pool_targets: Sequence[Target] | None = None,
    ) -> None:
        self.reward_name = check_env_reward("stacking", reward)
        self.pool_version = pool
        own = target_pool(n_blocks, pool) if pool_targets is None else tuple(pool_targets)
        self.pool: tuple[Target, ...] = select_targets(own, targets)
        super().__init__(batch_size, seed)
        self.n_blocks, self.grid_size = n_blocks, (int(grid_size[0]), int(grid_size[1]))
        self.max_steps = int(max_steps) if max_steps is not None else n_blocks * sum(self.grid_size)
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        self._build_pool_tensors()
        self.stability = StabilityCache(backend, self.grid_size, n_blocks, cache, check_kwargs)
        self.observation_spec = self._make_observation_spec()
        self._init_state()

    # ----------------------------------------------------------------- setup
    def _build_pool_tensors(self) -> None:
        h, w = self.grid_size
        cells = h * w
        places = torch.tensor([t.placements(self.grid_size) for t in self.pool], dtype=torch.int64)
        self.pool_placements = places  # [T, n_blocks, 3]: (orient, row, col)
        grids = np.stack([t.grid(self.grid_size) for t in self.pool]).reshape(len(self.pool), cells)
        self.pool_grids = torch.from_numpy(grids)  # uint8 [T, H*W]
        dist = np.stack([rewards.distance_map(g.reshape(h, w)) for g in grids])
        self.pool_dist = torch.from_numpy(dist.reshape(len(self.pool), cells)).long()  # [T, H*W]
        self.pool_size = self.pool_grids.long().sum(dim=1)  # target cells [T]
        # one gather gives both sums over a block's 5 cells: packed = dist * PACK + in-target
        self._packed = (self.pool_dist * PACK + self.pool_grids.long()).reshape(-1)
        self._offsets = CELL_ROWS * w + CELL_COLS  # [orient, 5] flat offsets of a block's cells

    def _make_observation_spec(self) -> Composite:
        b, (h, w) = self.batch_size, self.grid_size
        flags = {k: flag_spec(b) for k in EVENT_KEYS}
        counts = {k: count_spec(b) for k in ("episode_steps", "blocks_placed", "target_index")}
        grids = {k: grid_spec(b, h, w) for k in ("observation", "achieved_goal", "desired_goal", "outcome")}
        ratio = Unbounded(shape=(*b, 1), dtype=torch.float32)
        return Composite(**grids, **flags, **counts, overlap_ratio=ratio, shape=b)

    def _init_state(self) -> None:
        n, (h, w) = self.n_envs, self.grid_size
        zeros = lambda dtype=torch.int64: torch.zeros(n, dtype=dtype)  # noqa: E731
        self.background = torch.zeros(n, h * w, dtype=torch.uint8)  # placed blocks
        self.codes = torch.zeros(n, self.n_blocks, dtype=torch.int64)  # placed block codes
        self.placed, self.target, self.steps = zeros(), zeros(), zeros()
        self.orient, self.row, self.col = zeros(), zeros(), zeros()  # the moving block
        # ... and its orientation's extent and cell offsets, looked up once per spawn
        self.block_h, self.block_w = zeros(), zeros()
        self.block_offsets = torch.zeros(n, BLOCK_LENGTH_CELLS, dtype=torch.int64)
        self.active = zeros(torch.bool)  # a moving block exists
        self.cells = torch.zeros(n, BLOCK_LENGTH_CELLS, dtype=torch.int64)  # its flat cells
        # |background AND target| and d(background) (Manhattan), kept incrementally
        self.bg_overlap, self.bg_distance = zeros(), zeros()
        self.overlap, self.distance = zeros(), zeros()  # the same for the current state
        self.outcome_overlap, self.outcome_distance = zeros(), zeros()  # ... and for ``outcome``
        self.desired = torch.zeros(n, h, w, dtype=torch.uint8)  # target grid per env
        self.size = torch.ones(n)  # target cells per env, float32
        self.placement = torch.zeros(n, dtype=torch.int64)  # this step's release score (+1/-1/0)
        self.spawned = zeros(torch.bool)  # the moving block was spawned on the last step
        self._last_grids: tuple[torch.Tensor, torch.Tensor] | None = None  # the last (state, outcome)

    # ----------------------------------------------------------------- reset
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        idx = self.reset_mask(tensordict).nonzero().squeeze(1)
        if len(idx):
            # out of place: the tensors handed out in the previous TensorDict stay unchanged
            new = self.randint(len(self.pool), len(idx))
            self.target = self.target.index_copy(0, idx, new)
            self.placed, self.steps = self.placed.index_fill(0, idx, 0), self.steps.index_fill(0, idx, 0)
            self.desired = self.pool_grids.index_select(0, self.target).view(self.n_envs, *self.grid_size)
            self.size = self.pool_size.index_select(0, self.target).float()
            for t in (self.background, self.codes, self.bg_overlap, self.bg_distance):
                t.index_fill_(0, idx, 0)
            self._spawn(idx)
        false = torch.zeros(self.n_envs, dtype=torch.bool)
        # envs not reset keep their last outcome (``maybe_reset`` relies on unchanged entries)
        kept = self.spawned.index_fill(0, idx, False)
        partial = len(idx) < self.n_envs and self._last_grids is not None
        return self._observe(false, false, false, kept, rows=idx if partial else None)

    def _spawn(self, idx: torch.Tensor) -> torch.Tensor:
        """Spawn the next target block in the top rows of envs ``idx`` (int64 [K]); bool [N]: blocked."""
        k = self.placed.index_select(0, idx).clamp(max=self.n_blocks - 1)
        orient = self.pool_placements[self.target.index_select(0, idx), k, 0]
        width, offsets = BLOCK_W.index_select(0, orient), self._offsets.index_select(0, orient)
        self.orient.index_copy_(0, idx, orient)
        self.block_h.index_copy_(0, idx, BLOCK_H.index_select(0, orient))
        self.block_w.index_copy_(0, idx, width)
        self.block_offsets.index_copy_(0, idx, offsets)
        self.row.index_fill_(0, idx, 0)
        col = self.randint(self.grid_size[1] - width + 1, len(idx))
        self.col.index_copy_(0, idx, col)
        cells = self._cells(torch.zeros_like(col), col, offsets)
        self.cells.index_copy_(0, idx, cells)
        blocked = torch.zeros(self.n_envs, dtype=torch.bool)
        blocked[idx] = self.background.index_select(0, idx).gather(1, cells).amax(dim=1) > 0
        self.active.index_fill_(0, idx, True)
        self.active &= ~blocked
        return blocked

    # ------------------------------------------------------------------ step
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self.read_action(tensordict)
        prev_overlap, prev_distance = self.overlap, self.distance
        row = self.row + (action == DOWN).long()
        col = self.col + (action == RIGHT).long() - (action == LEFT).long()
        cells = self._cells(row, col)
        collision = self.active & (self._outside(row, col) | self._overlaps(cells))
        moved = self.active & ~collision
        self.row = torch.where(moved, row, self.row)
        self.col = torch.where(moved, col, self.col)
        self.cells = torch.where(moved.unsqueeze(1), cells, self.cells)
        release = moved & self._supported()
        collapse, finished, blocked, spawned = self._release(release)
        self.steps = self.steps + 1
        out = self._observe(collision | blocked, collapse, finished, spawned)
        failed = collision | blocked | collapse
        out.set("reward", self._reward(prev_overlap, prev_distance, out.get("is_success"), failed))
        return out

    def _outside(self, row: torch.Tensor, col: torch.Tensor) -> torch.Tensor:
        h, w = self.grid_size
        return (col < 0) | (col + self.block_w > w) | (row + self.block_h > h)

    def _cells(self, row: torch.Tensor, col: torch.Tensor, offsets: torch.Tensor | None = None) -> torch.Tensor:
        """Flat indices int64 [K, 5] of the cells of blocks at (row, col) (int64 [K]) with cell
        ``offsets`` [K, 5] (default: the moving blocks', K = N).

        Clamped into the grid; callers rule out blocks outside the grid separately.
        """
        base = (row * self.grid_size[1] + col).unsqueeze(1)
        cells = self.grid_size[0] * self.grid_size[1]
        return (base + (self.block_offsets if offsets is None else offsets)).clamp_(0, cells - 1)

    def _overlaps(self, cells: torch.Tensor) -> torch.Tensor:
        return self.background.gather(1, cells).amax(dim=1) > 0

    def _supported(self) -> torch.Tensor:
        """bool [N]: the moving block rests on the ground or on a placed block."""
        h, w = self.grid_size
        ground = self.row + self.block_h >= h
        # one row down: the cells right below the block, plus (standing) its own cells, which
        # are never in the background
        below = (self.cells + w).clamp_(max=h * w - 1)
        return ground | self._overlaps(below)

    def _target_sums(
        self, cells: torch.Tensor, mask: torch.Tensor | None = None, rows: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """int64 [K] (target cells, summed distance map) under ``cells`` [K, 5] of the envs ``rows``
        (int64 [K]; default all N), zero off ``mask`` (bool [K]; default none)."""
        target = self.target if rows is None else self.target.index_select(0, rows)
        flat = (target * self.background.shape[1]).unsqueeze(1) + cells
        packed = torch.take(self._packed, flat).sum(dim=1)
        packed = packed if mask is None else packed * mask.long()
        return packed & (PACK - 1), packed >> PACK_BITS

    def _release(self, release: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Place released blocks that stand; bool [N] (collapse, finished, next spawn blocked, spawned)."""
        none = torch.zeros_like(release)
        self.placement = torch.zeros(self.n_envs, dtype=torch.int64)
        idx = release.nonzero().squeeze(1)
        if not len(idx):
            return none, none, none, none
        h, w = self.grid_size
        codes = self.codes.index_select(0, idx)
        code = 1 + self.orient.index_select(0, idx) * h * w + self.row.index_select(0, idx) * w
        codes.scatter_(1, self.placed.index_select(0, idx).unsqueeze(1), (code + self.col.index_select(0, idx)).unsqueeze(1))
        ok = self.stability.stable(codes)
        put = idx[ok]  # envs whose released block stands
        stands = none.index_fill(0, put, True)
        self.codes.index_copy_(0, put, codes[ok])
        cells = self.cells.index_select(0, put)
        ones = torch.ones(len(put), dtype=torch.bool)
        placed = self.background.index_select(0, put).scatter_add_(1, cells, _expand_cells(ones))
        _copy_rows(self.background, put, placed, inplace=True)
        overlap, distance = self._target_sums(cells, rows=put)
        # placement reward: +1 for a block at rest wholly inside the target, -1 with a cell outside
        self.placement.index_copy_(0, put, torch.where(overlap == BLOCK_LENGTH_CELLS, 1, -1))
        self.bg_overlap.index_add_(0, put, overlap)
        self.bg_distance.index_add_(0, put, distance)
        self.placed = self.placed + stands.long()
        self.active &= ~release
        finished = stands & (self.placed >= self.n_blocks)
        spawn = stands & ~finished
        spawn_idx = spawn.nonzero().squeeze(1)
        blocked = self._spawn(spawn_idx) if len(spawn_idx) else none
        return release & ~stands, finished, blocked, spawn

    # ----------------------------------------------------------- observation
    def _observe(
        self, collision: torch.Tensor, collapse: torch.Tensor, finished: torch.Tensor, spawned: torch.Tensor,
        rows: torch.Tensor | None = None,
    ) -> TensorDict:
        """The step's TensorDict; ``spawned`` bool [N]: the moving block was spawned on this step.

        ``rows`` (int64 [K]): only these envs changed since the last TensorDict (a partial reset);
        the grids of the others are copied from it instead of being rebuilt.
        """
        n, (h, w) = self.n_envs, self.grid_size
        self.spawned = spawned
        state, outcome = self._grids(rows)
        fg_overlap, fg_distance = self._fg_sums(rows)
        self.overlap = self.bg_overlap + fg_overlap
        self.distance = self.bg_distance + fg_distance
        kept = (~spawned).long()  # the outcome holds the moving block unless it was just spawned
        self.outcome_overlap = self.bg_overlap + fg_overlap * kept
        self.outcome_distance = self.bg_distance + fg_distance * kept
        # every target has n_blocks blocks, so a full background equals the target iff it covers it
        success = finished & (self.bg_overlap == self.size)
        terminated = collision | collapse | finished
        truncated = (self.steps >= self.max_steps) & ~terminated
        col = lambda t: t.unsqueeze(1)  # noqa: E731
        self._last_grids = (state, outcome)
        out = {
            "observation": state.view(n, h, w),
            "achieved_goal": state.view(n, h, w),  # the same memory: the state is the achieved goal
            "desired_goal": self.desired,  # replaced (never modified) on reset
            "outcome": outcome.view(n, h, w),
            "overlap_ratio": col(self.overlap.float() / self.size),
            "is_success": col(success),
            "collision": col(collision),
            "collapse": col(collapse),
            "terminated": col(terminated),
            "truncated": col(truncated),
            "done": col(terminated | truncated),
            "episode_steps": col(self.steps),  # never modified in place
            "blocks_placed": col(self.placed),
            "target_index": col(self.target),
        }
        return TensorDict(out, batch_size=self.batch_size)

    def _grids(self, rows: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """Flat uint8 [N, H*W] (state, outcome): the outcome is the background plus the moving block
        unless it was just spawned; the state adds the just-spawned ones. New tensors (out of place)."""
        bg, cells = self.background, self.cells
        active, spawned = self.active, self.spawned
        if rows is not None:
            bg, cells = bg.index_select(0, rows), cells.index_select(0, rows)
            active, spawned = active.index_select(0, rows), spawned.index_select(0, rows)
        outcome = bg.clone().scatter_add_(1, cells, _expand_cells(active & ~spawned))
        state = outcome.clone().scatter_add_(1, cells, _expand_cells(active & spawned))
        if rows is None:
            return state, outcome
        assert self._last_grids is not None  # _reset passes rows only after a first TensorDict
        last_state, last_outcome = self._last_grids
        return _copy_rows(last_state, rows, state), _copy_rows(last_outcome, rows, outcome)

    def _fg_sums(self, rows: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """int64 [N] (target cells, summed distance map) under the moving blocks (0 where none);
        with ``rows``, only those envs' are recomputed and the others kept from the last step."""
        if rows is None:
            return self._target_sums(self.cells, self.active)
        fg_overlap, fg_distance = self.overlap - self.bg_overlap, self.distance - self.bg_distance
        part = self._target_sums(self.cells.index_select(0, rows), self.active.index_select(0, rows), rows)
        return fg_overlap.index_copy(0, rows, part[0]), fg_distance.index_copy(0, rows, part[1])

    def _reward(
        self, prev_overlap: torch.Tensor, prev_distance: torch.Tensor, success: torch.Tensor,
        failed: torch.Tensor,
    ) -> torch.Tensor:
        """float32 [N, 1]: ``rewards.compute_reward(name, achieved, next achieved, desired,
        outcome=next outcome, failed=failed)``, incrementally.

        Exact: overlaps count cells and Manhattan distances are integers. "placement" adds the score
        of this step's release (``_release``), which no pair of grids shows.
        """
        r = success.to(torch.float32)
        if self.reward_name == "placement":
            r = r + self.placement.unsqueeze(1).float()
        elif self.reward_name == "overlap":
            r = r + torch.sign(self.outcome_overlap - prev_overlap).unsqueeze(1).float()
        elif self.reward_name == "distance":
            r = r - torch.sign(self.outcome_distance - prev_distance).unsqueeze(1).float()
        return r.masked_fill(failed.unsqueeze(1), 0.0)

    # ------------------------------------------------------------- extras
    @property
    def cache_stats(self) -> CacheStats:
        """Stability lookups answered from the cache (hits) and by the backend (misses)."""
        return self.stability.stats

    def expert_action(self) -> torch.Tensor:
        """int64 [N]: the scripted planner: slide over the target column, then drop."""
        idx = self.placed.clamp(max=self.n_blocks - 1)
        goal_col = self.pool_placements[self.target, idx, 2]
        action = torch.full((self.n_envs,), DOWN, dtype=torch.int64)
        action[self.col < goal_col] = RIGHT
        action[self.col > goal_col] = LEFT
        return action

    def goal_image(self, i: int = 0, cell_px: int = 16) -> np.ndarray:
        """Orthographic front view of env ``i``'s target, RGB uint8 [H * cell_px + ground band,
        W * cell_px, 3] (``goalrl.envs.drawing.render_grid``)."""
        target = self.pool[int(self.target[i])]
        return render_grid(target.placements(self.grid_size), self.grid_size, cell_px)

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.stability.close()
        super().close(raise_if_closed=raise_if_closed)
