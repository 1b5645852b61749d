"""Baxter executes a target-stacking episode: grasp each spawned block, follow the agent's moves, release.

Grid: the envs' grid (goalrl.envs.blocks: block extents ``BLOCK_ROWS`` / ``BLOCK_COLS``, depth
``BLOCK_DEPTH_CELLS``, orientations ``LYING`` / ``STANDING`` named by ``ORIENT_NAMES``) laid out as a
vertical plane of ``columns`` x ``rows`` square cells of side ``cell`` m standing on the table in the
work plane y = 0 in front of the robot, centred on x = 0. The robot's cells are 3 cm (``CELL``), not
the env's 5 cm, so the whole grid lies within the right arm's verified reach. Each block is
``side_gap`` (``SIDE_GAP``, 2 mm) narrower in x than its cells, centred on them, so blocks the env
puts side by side stand that far apart: flush, a sub-mm control error of the held block would push
its neighbour, and the descent would stop at once on the side contact.

The robot counts rows from the table up: a robot cell is ``(col, row)`` with col 0 the left-most
column (smallest x) and row 0 the lowest row, naming the lower-left cell of the block. The envs
count rows from the top and name the top-left cell; ``flip_row`` converts one into the other and
``StackingLayout.placement`` gives the env placement ``(orient, row, col)`` of a robot cell.

``execute_stacking_episode`` spawns each block in the gripper at the first cell of its path, moves
it cell by cell along the path by IK, lowers it until it touches the table or the structure,
releases it, and finally simulates ``check_seconds`` of full physics with the arm parked above.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from goalrl.backends import default_tau
from goalrl.envs.blocks import (
    BLOCK_COLS,
    BLOCK_DEPTH_CELLS,
    BLOCK_LENGTH_CELLS,
    BLOCK_ROWS,
    LYING,
    ORIENT_NAMES,
    STANDING,
    Placement,
    paint,
)
from goalrl.robot.primitives import (
    CHECK_SECONDS,
    StepLog,
    carry_block,
    check_by_physics,
    log_step,
)
from goalrl.robot.sim import BaxterSim
from goalrl.scene import Block, Scene

CELL = 0.03  # m: one robot grid cell = one block height (the env's CELL_SIZE is out of reach)
COLUMNS = 15  # cells across (x); 0.45 m at CELL, all within the right arm's reach
ROWS = 10  # cells up (z); 0.30 m at CELL
SIDE_GAP = 0.002  # m: each block is this much narrower in x than its cells (neighbours stand apart)
MOVES = {"left": (-1, 0), "right": (1, 0), "down": (0, -1)}  # (d col, d row) in robot cells
CLEARANCE = 0.02  # m: travel height above the grid's top when approaching a spawn cell
PARK_HEIGHT = 0.1  # m: where the arm waits above the grid during the final check


def flip_row(orient: int, row: int, rows: int) -> int:
    """A block's row counted from the other end of a grid of ``rows`` rows: the env's top row
    (row 0 at the top) <-> the robot's bottom row (row 0 on the table). Its own inverse."""
    return rows - row - BLOCK_ROWS[orient]


@dataclass(frozen=True)
class StackingLayout:
    """Geometry of the target-stacking grid in the world frame (m)."""

    cell: float = CELL
    columns: int = COLUMNS
    rows: int = ROWS
    side_gap: float = SIDE_GAP

    @property
    def grid_size(self) -> tuple[int, int]:
        """(H, W) cells: the envs' grid size of this layout."""
        return self.rows, self.columns

    @property
    def origin_x(self) -> float:
        """World x (m) of the grid's left edge."""
        return -self.columns * self.cell / 2

    def placement(self, orientation: str, cell: tuple[int, int]) -> Placement:
        """The env placement ``(orient, row, col)`` (top-left cell, row 0 at the top) of the block
        of ``orientation`` whose lower-left robot cell is ``cell``."""
        orient = orient_code(orientation)
        col, row = cell
        return orient, flip_row(orient, row, self.rows), col

    def block(self, orientation: str, cell: tuple[int, int]) -> Block:
        """The pybullet block of ``orientation`` whose lower-left cell is ``cell``.

        Its centre is that of ``goalrl.envs.blocks.scene_of`` of ``placement(...)`` up to float
        rounding, and its size that block's less ``side_gap`` in x (a test checks both).
        """
        orient = orient_code(orientation)
        w, h = BLOCK_COLS[orient], BLOCK_ROWS[orient]
        col, row = cell
        center = (self.origin_x + (col + w / 2) * self.cell, 0.0, (row + h / 2) * self.cell)
        size = (w * self.cell - self.side_gap, BLOCK_DEPTH_CELLS * self.cell, h * self.cell)
        return Block(center=center, size=size)

    def check(self, orientation: str, cell: tuple[int, int]) -> None:
        """Raise ValueError when the block at ``cell`` leaves the grid (the envs' rule)."""
        try:
            paint([self.placement(orientation, cell)], self.grid_size)
        except ValueError as exc:
            raise ValueError(f"{orientation} block at cell {cell} leaves the "
                             f"{self.columns} x {self.rows} grid") from exc


def orient_code(orientation: str) -> int:
    """The envs' orientation code (``LYING`` / ``STANDING``) of ``"lying"`` / ``"standing"``."""
    if orientation not in ORIENT_NAMES:
        raise ValueError(f"unknown orientation {orientation!r}; choose 'lying' or 'standing'")
    return ORIENT_NAMES.index(orientation)


@dataclass(frozen=True)
class BlockPlan:
    """One block of an episode: its orientation and the cells it visits (spawn first, rest last)."""

    orientation: str
    path: tuple[tuple[int, int], ...]


@dataclass
class EpisodeResult:
    """Outcome of an executed episode.

    intended: the target built exactly (Scene of the plans' last cells). placed: each block's
    centre (N, 3) m at the moment it was released; final: after ``check_seconds`` of physics.
    errors: |final - intended| per block (m); settle: |final - placed| per block (m).
    built: every error <= tau; stable: every settle displacement <= tau (the paper's label).
    """

    intended: Scene
    placed: np.ndarray
    final: np.ndarray
    errors: np.ndarray
    settle: np.ndarray
    tau: float
    built: bool
    stable: bool
    logs: list[StepLog] = field(default_factory=list)


def path_from_moves(start: tuple[int, int], moves: Sequence[str]) -> tuple[tuple[int, int], ...]:
    """Cells visited from ``start`` by the moves ("left", "right", "down"), start included."""
    cells = [start]
    for m in moves:
        if m not in MOVES:
            raise ValueError(f"unknown move {m!r}; choose one of {sorted(MOVES)}")
        dc, dr = MOVES[m]
        cells.append((cells[-1][0] + dc, cells[-1][1] + dr))
    return tuple(cells)


def layout_for_grid(grid_size: tuple[int, int], cell: float = CELL,
                    side_gap: float = SIDE_GAP) -> StackingLayout:
    """The layout of an env grid of ``grid_size`` = (H, W) cells (goalrl.envs convention)."""
    h, w = grid_size
    return StackingLayout(cell=cell, columns=w, rows=h, side_gap=side_gap)


def plan_from_env(orient: int, path: Sequence[tuple[int, int]],
                  grid_size: tuple[int, int]) -> BlockPlan:
    """A BlockPlan from the env's moving-block positions: ``orient`` (``LYING`` / ``STANDING``) and
    the block's top-left ``(row, col)`` per step with row 0 at the top (goalrl.envs.blocks)."""
    rows = grid_size[0]
    return BlockPlan(ORIENT_NAMES[orient],
                     tuple((col, flip_row(orient, row, rows)) for row, col in path))


def plan_from_masks(masks: Sequence[np.ndarray]) -> BlockPlan:
    """A BlockPlan from the moving block's cells at each step: bool [H, W] grids, row 0 at the
    top (e.g. ``observation > 0`` minus the placed structure, one grid per env step)."""
    path, orient = [], None
    for k, m in enumerate(masks):
        rows, cols = np.nonzero(m)
        if rows.size != BLOCK_LENGTH_CELLS:
            raise ValueError(f"step {k}: the moving block covers {rows.size} cells, "
                             f"expected {BLOCK_LENGTH_CELLS}")
        o = LYING if np.ptp(rows) == 0 else STANDING
        if orient is not None and o != orient:
            raise ValueError(f"step {k}: the moving block changed orientation")
        orient = o
        path.append((int(rows.min()), int(cols.min())))
    if orient is None:
        raise ValueError("no steps given")
    return plan_from_env(orient, path, masks[0].shape)


def execute_stacking_episode(
    sim: BaxterSim,
    plans: Sequence[BlockPlan],
    layout: StackingLayout | None = None,
    frame_every: int | None = None,
    check_seconds: float = CHECK_SECONDS,
) -> EpisodeResult:
    """Build ``plans`` with Baxter in ``sim`` (a fresh BaxterSim), then check them by physics.

    ``frame_every``: grab a camera frame every that many steps (None: none).
    """
    layout = layout or StackingLayout()
    _validate(plans, layout)
    intended = Scene(tuple(layout.block(pl.orientation, pl.path[-1]) for pl in plans))
    logs: list[StepLog] = []
    placed = np.array([_place_one(sim, plan, layout, k, logs, frame_every)
                       for k, plan in enumerate(plans)])
    final = check_by_physics(sim, layout.rows * layout.cell + PARK_HEIGHT, check_seconds)
    log_step(sim, logs, "checked", len(plans) - 1, None, frame_every is not None)
    tau = default_tau(intended)
    errors = np.linalg.norm(final - intended.centers, axis=1)
    settle = np.linalg.norm(final - placed, axis=1)
    return EpisodeResult(intended, placed, final, errors, settle, tau,
                         bool(errors.max() <= tau), bool(settle.max() <= tau), logs)


def _place_one(sim: BaxterSim, plan: BlockPlan, layout: StackingLayout, k: int,
               logs: list[StepLog], frame_every: int | None) -> np.ndarray:
    """Spawn, carry and release block ``k``; return its centre (3,) m at the release."""
    blocks = [layout.block(plan.orientation, c) for c in plan.path]

    def log(event: str, i: int) -> None:
        log_step(sim, logs, event, k, plan.path[i], _due(frame_every, len(logs)))

    travel = layout.rows * layout.cell + CLEARANCE
    return carry_block(sim, blocks[0].size, [np.array(b.center) for b in blocks], travel, log)


def _due(every: int | None, n: int) -> bool:
    return every is not None and n % every == 0


def _validate(plans: Sequence[BlockPlan], layout: StackingLayout) -> None:
    if not plans:
        raise ValueError("an episode needs at least one block plan")
    for i, plan in enumerate(plans):
        if not plan.path:
            raise ValueError(f"block {i}: empty path")
        for a, b in zip(plan.path, plan.path[1:], strict=False):
            if (b[0] - a[0], b[1] - a[1]) not in MOVES.values():
                raise ValueError(f"block {i}: {a} -> {b} is not a left, right or down move")
        for c in plan.path:
            layout.check(plan.orientation, c)
