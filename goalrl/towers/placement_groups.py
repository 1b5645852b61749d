"""Training scenes for single-block stacking: a single-layer structure plus one candidate block.

The 16 tower groups hold one block per level, but the test structures of single-block stacking
(``goalrl.placement.scenes``) stand blocks side by side and bridge gaps, and half of the
candidates are a block standing upright, which no tower has. A mask classifier that must rank
candidates therefore learns from scenes drawn like the test-time queries (the paper: "exploit the
domain knowledge to synthesize data"): groups ``{n}B-2D-Place`` (n = 3..7 blocks in all), each a
structure of n - 1 lying blocks that stands by itself (grid backend's analytic check), with one
more block lying (9 of 14) or standing (5 of 14) at a uniform position on the structure's top-most
block, resting on the highest block under it. Whether the whole scene stands is decided later by a
physics backend, like every tower.
"""

from __future__ import annotations

import numpy as np

from goalrl.backends.grid import analytic_stable
from goalrl.scene import Block, Scene
from goalrl.towers.sampling import BLOCK_SIZE, PLACEMENT_GROUPS, rest_height

__all__ = ["LYING", "PLACEMENT_GROUPS", "STANDING", "sample_placement"]

LYING = BLOCK_SIZE  # m: the towers' block, long side along x
STANDING = (1.0, 1.0, 3.0)  # m: the same block upright
STANDING_PROB = 5 / 14  # the paper's 9 horizontal + 5 vertical candidates per surface
MAX_GROUND = 3  # blocks side by side on the ground, at most
GROUND_GAP = (0.05, 0.6)  # m: gap between neighbouring ground blocks (bridges span them)
DROP_MARGIN = 1.2  # m: upper blocks land within the structure's x extent widened by this
MAX_STRUCTURE_TRIES = 200  # structures drawn before giving up on one that stands


def sample_placement(group: str, rng: np.random.Generator) -> Scene:
    """A standing structure of n - 1 lying blocks and one placed block (the last), in y = 0."""
    n = int(group.split("B-")[0])
    for _ in range(MAX_STRUCTURE_TRIES):
        structure = _structure(n - 1, rng)
        if analytic_stable(Scene(tuple(structure)), validate=False)[0]:
            blocks = (*structure, _placed_block(structure, rng))
            return Scene(blocks, meta={"group": group})
    raise RuntimeError(f"no standing structure for {group} in {MAX_STRUCTURE_TRIES} tries")


def _structure(n: int, rng: np.random.Generator) -> list[Block]:
    ground = int(rng.integers(1, min(MAX_GROUND, n) + 1))
    blocks = _ground_row(ground, rng)
    while len(blocks) < n:
        lo = min(b.center[0] - b.size[0] / 2 for b in blocks) - DROP_MARGIN + LYING[0] / 2
        hi = max(b.center[0] + b.size[0] / 2 for b in blocks) + DROP_MARGIN - LYING[0] / 2
        blocks.append(_upper_block(lo, hi, blocks, rng))
    return blocks


def _upper_block(lo: float, hi: float, below: list[Block], rng: np.random.Generator) -> Block:
    """A lying block dropped at a uniform x in [lo, hi] that lands on the structure (not the
    ground), so structures grow into piles and bridges like the test scenes."""
    for _ in range(MAX_STRUCTURE_TRIES):
        block = _rest(float(rng.uniform(lo, hi)), LYING, below)
        if block.center[2] > LYING[2]:
            return block
    raise RuntimeError("no drop position lands on the structure")


def _ground_row(count: int, rng: np.random.Generator) -> list[Block]:
    xs = [0.0]
    for _ in range(count - 1):
        xs.append(xs[-1] + LYING[0] + float(rng.uniform(*GROUND_GAP)))
    shift = (xs[0] + xs[-1]) / 2
    return [Block((x - shift, 0.0, LYING[2] / 2), LYING) for x in xs]


def _placed_block(structure: list[Block], rng: np.random.Generator) -> Block:
    top = max(structure, key=lambda b: (round(b.top, 9), b.size[0]))
    size = STANDING if rng.random() < STANDING_PROB else LYING
    half = top.size[0] / 2
    x = float(rng.uniform(top.center[0] - half, top.center[0] + half))
    return _rest(x, size, structure)


def _rest(x: float, size: tuple[float, float, float], below: list[Block]) -> Block:
    """A block of ``size`` centred at ``x`` (y = 0), resting on the highest block under it."""
    z = rest_height(x, 0.0, (size[0] / 2, size[1] / 2), below)
    return Block((x, 0.0, z + size[2] / 2), size)
