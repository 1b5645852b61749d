"""Tower generators for the paper's 16 scene groups ``{4,6,10,14}B-{2D,3D}-{Uni,NonUni}``.

``sample_tower(group, rng, generator)`` dispatches to a generator of ``GENERATORS``: "dropper"
(``goalrl.towers.dropper``, the default: the heightmap dropper of Battaglia et al.'s framework,
Tetris-like 2D towers with upright blocks; see docs/dataset.md, "Generators") or "column" (here:
one block per level, the datasets made before the dropper).

The column generator builds towers bottom-up: each new block is dropped
straight down at a random horizontal offset around the tower axis and comes to rest on the ground
or on the highest block below its footprint, so no two blocks ever interpenetrate. Nothing is
simulated here; whether a tower stands is decided later by a physics backend.

Blocks are ``BLOCK_SIZE`` = 3 x 1 x 1 m (long side horizontal). In 2D groups every block lies in one
depth plane (y = 0) with its long side along x, Tetris-like. In 3D groups a block may be turned
90 degrees in yaw and offset in depth, so the tower has several layers, many of them occluded.
NonUni blocks have two of their three dimensions scaled by a truncated normal N(1, sigma^2)
restricted to [1 - delta, 1 + delta].
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from goalrl.core.registry import Registry
from goalrl.scene import Block, Scene

BLOCK_COUNTS = (4, 6, 10, 14)
DEPTHS = ("2D", "3D")
SIZINGS = ("Uni", "NonUni")
SCENE_GROUPS: tuple[str, ...] = tuple(
    f"{n}B-{d}-{s}" for n in BLOCK_COUNTS for d in DEPTHS for s in SIZINGS
)

# single-block stacking's training scenes: a structure + one placed block (placement_towers.py)
PLACEMENT_GROUPS: tuple[str, ...] = tuple(f"{n}B-2D-Place" for n in (3, 4, 5, 6, 7))

BLOCK_SIZE = (3.0, 1.0, 1.0)  # m: long side (x), depth (y), height (z): the paper's 1 x 1 x 3
NONUNI_SIGMA = 0.1  # standard deviation of the NonUni scale factor (dimensionless)
NONUNI_DELTA = 0.2  # NonUni scale factors lie in [1 - delta, 1 + delta]
YAW_TURN_PROB = 0.5  # 3D: probability that a block is turned 90 degrees about z
# m: half-width of the uniform offset of each new block around the tower axis, along x (by depth
# setting and block count) and along y (3D only, by block count). Wider spreads give more overhangs
# and so more collapses; they are set so that a fair share of every group stands unaided.
OFFSET_SPREAD = {
    "2D": {4: 1.45, 6: 1.45, 10: 1.4, 14: 1.3},
    "3D": {4: 0.6, 6: 0.55, 10: 0.5, 14: 0.45},
}
DEPTH_SPREAD = {4: 0.45, 6: 0.4, 10: 0.4, 14: 0.35}
SUPPORT_EPS = 1e-9  # m: footprints must overlap by more than this for one block to rest on another

DEFAULT_GENERATOR = "dropper"  # of sample_tower and of new datasets (towers.jobs.GenerateConfig)
# Tower generators by name: f(group, rng) -> Scene. "column" is the one described above; "dropper"
# (goalrl.towers.dropper) drops blocks on a heightmap as Battaglia et al.'s framework does.
GENERATORS: Registry[Callable[[str, np.random.Generator], Scene]] = Registry("generator", {
    "column": "goalrl.towers.sampling:sample_column",
    "dropper": "goalrl.towers.dropper:sample_dropper",
})
# The placement groups' one sampler (goalrl.towers.placement_groups), looked up by name so that
# this module, which placement_groups builds on, never imports it.
PLACEMENT_SAMPLER: Registry[Callable[[str, np.random.Generator], Scene]] = Registry(
    "placement sampler", {"placement": "goalrl.towers.placement_groups:sample_placement"})


@dataclass(frozen=True)
class GroupSpec:
    """A scene group's parameters: block count, stacking depth ("2D"/"3D"), uniform sizes."""

    name: str
    n_blocks: int
    depth: str
    uniform: bool


def parse_group(group: str) -> GroupSpec:
    """Parse a group name such as ``"10B-2D-Uni"`` (or a placement group such as ``"5B-2D-Place"``,
    see ``goalrl.towers.placement_groups``); ValueError listing the choices otherwise."""
    if group not in SCENE_GROUPS and group not in PLACEMENT_GROUPS:
        raise ValueError(
            f"unknown scene group {group!r}; choose from {', '.join(SCENE_GROUPS + PLACEMENT_GROUPS)}"
        )
    count, depth, sizing = group.split("-")
    return GroupSpec(group, int(count[:-1]), depth, sizing != "NonUni")


def scene_rng(seed: int, group: str, index: int) -> np.random.Generator:
    """The generator owned by scene ``index`` of ``group``: independent of every other scene.

    Seeded from (seed, crc32(group), index), so any worker can build any scene in any order.
    """
    if seed < 0 or index < 0:
        raise ValueError(f"seed and index must be non-negative, got seed={seed}, index={index}")
    return np.random.default_rng([seed, zlib.crc32(group.encode()), index])


def sample_tower(group: str, rng: np.random.Generator, generator: str = DEFAULT_GENERATOR) -> Scene:
    """Build one tower of ``group`` bottom-up from ``rng`` with the named ``generator`` (see
    ``GENERATORS``); the result passes ``Scene.validate()`` and its ``meta`` holds ``{"group": group}``.

    Placement groups are always drawn by ``placement_groups.sample_placement``, whatever the generator.
    """
    GENERATORS.check(generator)
    parse_group(group)
    if group in PLACEMENT_GROUPS:
        return PLACEMENT_SAMPLER.get("placement")(group, rng)
    return GENERATORS.get(generator)(group, rng)


def sample_column(group: str, rng: np.random.Generator) -> Scene:
    """The "column" generator: each block dropped at a random offset around the tower axis (above)."""
    spec = parse_group(group)
    placed: list[Block] = []
    for _ in range(spec.n_blocks):
        placed.append(_drop_block(spec, placed, rng))
    return Scene(tuple(placed), meta={"group": group})


def _drop_block(spec: GroupSpec, placed: list[Block], rng: np.random.Generator) -> Block:
    size = block_size(spec.uniform, rng)
    turned = spec.depth == "3D" and rng.random() < YAW_TURN_PROB
    spread = OFFSET_SPREAD[spec.depth][spec.n_blocks]
    x = float(rng.uniform(-spread, spread))
    y = 0.0
    if spec.depth == "3D":
        y = float(rng.uniform(-DEPTH_SPREAD[spec.n_blocks], DEPTH_SPREAD[spec.n_blocks]))
    half = _half_extents(size, turned)
    z = rest_height(x, y, half, placed)
    return Block((x, y, z + size[2] / 2), size, math.pi / 2 if turned else 0.0)


def block_size(uniform: bool, rng: np.random.Generator) -> tuple[float, float, float]:
    """A block's (long, depth, height) in m: ``BLOCK_SIZE``, or NonUni-scaled (two of the three)."""
    if uniform:
        return BLOCK_SIZE
    keep = int(rng.integers(3))  # the one dimension left unscaled
    scale = [1.0 if k == keep else _truncated_normal(rng) for k in range(3)]
    sx, sy, sz = (BLOCK_SIZE[k] * scale[k] for k in range(3))
    return (sx, sy, sz)


def _truncated_normal(rng: np.random.Generator) -> float:
    """One draw of N(1, NONUNI_SIGMA^2) restricted to [1 - NONUNI_DELTA, 1 + NONUNI_DELTA]."""
    while True:
        v = float(rng.normal(1.0, NONUNI_SIGMA))
        if abs(v - 1.0) <= NONUNI_DELTA:
            return v


def _half_extents(size: tuple[float, float, float], turned: bool) -> tuple[float, float]:
    """Half extents of the footprint along world x and y (yaw is 0 or 90 degrees)."""
    return (size[1] / 2, size[0] / 2) if turned else (size[0] / 2, size[1] / 2)


def rest_height(x: float, y: float, half: tuple[float, float], placed: list[Block]) -> float:
    """Height (m) where a block with footprint centre (x, y) lands: the ground or the top below."""
    z = 0.0
    for b in placed:
        bx, by = _half_extents(b.size, not _is_unturned(b.yaw))
        overlap_x = min(x + half[0], b.center[0] + bx) - max(x - half[0], b.center[0] - bx)
        overlap_y = min(y + half[1], b.center[1] + by) - max(y - half[1], b.center[1] - by)
        if overlap_x > SUPPORT_EPS and overlap_y > SUPPORT_EPS:
            z = max(z, b.top)
    return z


def _is_unturned(yaw: float) -> bool:
    return abs(math.remainder(yaw, math.pi)) < 1e-9
