"""Baxter places one block on a structure: up to 3 attempts, success if any works (the paper).

Each attempt starts from a fresh copy of the structure on the table, spawns the block in the
gripper above its target pose, lowers it straight down, releases it on contact and simulates 2 s.
The attempt succeeds when the block lands at the target (centre within ``LANDING_TOLERANCE``) and
nothing moves more than tau afterwards. Execution noise: each attempt aims at the target plus an
offset drawn from N(0, ``jitter``^2) along x and y, from the rng passed in (0 disables it; the
simulation itself is deterministic, so noise-free attempts would all repeat the first one).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from goalrl.backends import default_tau
from goalrl.robot.primitives import StepLog, carry_block, check_by_physics, log_step
from goalrl.robot.sim import BaxterSim
from goalrl.scene import Block, Scene

PLACE_ATTEMPTS = 3  # the paper's number of attempts per candidate
PLACE_JITTER = 0.002  # m: standard deviation of the execution offset along x and y
LANDING_TOLERANCE = 0.005  # m: the block "lands at the candidate" within this distance
APPROACH_HEIGHT = 0.04  # m: the block is spawned this far above its target pose
PARK_ABOVE = 0.15  # m: the gripper waits this far above the structure's top during the check


@dataclass
class PlaceAttempt:
    """One attempt: aim offset (3,) m, landing error (m), largest structure / block settle (m)."""

    offset: np.ndarray
    landed_error: float
    structure_displacement: float
    settle: float
    success: bool
    logs: list[StepLog] = field(default_factory=list)


@dataclass
class PlaceResult:
    """All attempts made (stops at the first success); ``tau`` (m) of the structure + block."""

    success: bool
    attempts: list[PlaceAttempt]
    tau: float


def place_block(structure: Scene, block: Block, rng: np.random.Generator,
                attempts: int = PLACE_ATTEMPTS, jitter: float = PLACE_JITTER,
                frame_every: int | None = None) -> PlaceResult:
    """Place ``block`` (its intended pose, axis aligned) on ``structure`` with Baxter's right arm."""
    if attempts < 1:
        raise ValueError(f"attempts must be at least 1, got {attempts}")
    tau = default_tau(Scene((*structure.blocks, block)))
    made: list[PlaceAttempt] = []
    for _ in range(attempts):
        offset = np.array([*rng.normal(0.0, jitter, size=2), 0.0]) if jitter > 0 else np.zeros(3)
        made.append(_attempt(structure, block, offset, tau, frame_every))
        if made[-1].success:
            break
    return PlaceResult(made[-1].success, made, tau)


def _attempt(structure: Scene, block: Block, offset: np.ndarray, tau: float,
             frame_every: int | None) -> PlaceAttempt:
    logs: list[StepLog] = []
    target = np.array(block.center) + offset
    top = max((b.top for b in structure.blocks), default=0.0)
    with BaxterSim() as sim:
        for b in structure.blocks:
            sim.add_block(b.size, b.center)

        def log(event: str, i: int) -> None:
            log_step(sim, logs, event, len(structure), None, frame_every is not None)

        above = target + (0.0, 0.0, APPROACH_HEIGHT)
        released = carry_block(sim, block.size, [above, target], above[2] + block.size[2] / 2, log)
        final = check_by_physics(sim, top + block.size[2] + PARK_ABOVE)
        log("checked", 1)
    start = structure.centers
    moved = float(np.linalg.norm(final[:-1] - start, axis=1).max(initial=0.0))
    landed = float(np.linalg.norm(final[-1] - np.array(block.center)))
    settle = float(np.linalg.norm(final[-1] - released))
    ok = landed <= LANDING_TOLERANCE and moved <= tau and settle <= tau
    return PlaceAttempt(offset, landed, moved, settle, ok, logs)
