"""The "group" camera: one image scale per scene group, chosen so the group's towers fill the image.

The paper adjusts the camera "for the towers of different heights" and centres "the whole tower"
in the image. The fixed camera (``render.fixed_camera``) keeps one scale for all 16 groups, sized
for the tallest 14-block towers, so a 4-block tower spans about 15 % of the image side and a
block's short side is under 2 px at the tables' 64 px network input. The group camera keeps the
fixed camera's direction (front, ``render.ELEVATION_DEG``), clip planes and ground, and aims at
each tower's box centre, at one distance per group (``group_distance``): the distance at which
the widest foreground mask of ``CALIBRATION_TOWERS`` calibration towers reaches ``FILL`` of the way
from the image centre to its border (``calibrate``).

The calibration towers are drawn with ``scene_rng(CALIBRATION_SEED, group, i)`` (a seed no dataset
recipe uses), so the distance is a pure function of the group and the generator: the same in every
worker and every run, and the same for every scene of the group (zoom tells nothing inside a
group). ``CALIBRATED`` holds it for the default generator (``python -m goalrl.towers.framing
dropper`` prints it afresh; a test recomputes a group); another generator's groups are calibrated
in each process when first used (about 20 s a group). A dataset tower reaches the image border only if it is wider
or taller than the widest of the 1000 drawn: ``bench/framing.py`` counts such scenes and the
median mask size per group (docs/dataset.md).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from goalrl.backends.pybullet_render import CameraSpec
from goalrl.scene import Scene
from goalrl.towers import render
from goalrl.towers import sampling as towers

CALIBRATION_TOWERS = 1000  # towers drawn per group to set its distance
FILL = 0.96  # the widest calibration mask reaches 96 % of the way from the centre to the border
CALIBRATION_SIZE = 256  # px: the side of the calibration renders
CALIBRATION_SEED = 917_000_003  # their dataset seed (no recipe's: they are not in any dataset)

# group_distance's calibration, computed by ``python -m goalrl.towers.framing dropper`` (a test
# recomputes a group): generator -> group -> distance (m). Other generators: calibrated when used.
CALIBRATED: dict[str, dict[str, float]] = {
    "dropper": {
        "4B-2D-Uni": 20.784319,
        "4B-2D-NonUni": 22.374703,
        "4B-3D-Uni": 15.886447,
        "4B-3D-NonUni": 17.497774,
        "6B-2D-Uni": 27.660293,
        "6B-2D-NonUni": 28.542149,
        "6B-3D-Uni": 19.591679,
        "6B-3D-NonUni": 20.611414,
        "10B-2D-Uni": 44.786356,
        "10B-2D-NonUni": 49.316893,
        "10B-3D-Uni": 29.294384,
        "10B-3D-NonUni": 33.187932,
        "14B-2D-Uni": 58.774086,
        "14B-2D-NonUni": 61.43198,
        "14B-3D-Uni": 41.496298,
        "14B-3D-NonUni": 44.172285,
    },
}


def group_distance(group: str, generator: str = towers.DEFAULT_GENERATOR) -> float:
    """The group camera's eye-to-centre distance (m) for ``group``'s towers of ``generator``
    (``CALIBRATED``, else ``calibrate``)."""
    towers.parse_group(group)  # ValueError on a group that is not one
    known = CALIBRATED.get(generator, {}).get(group)
    return calibrate(group, generator) if known is None else known


@functools.cache
def calibrate(group: str, generator: str = towers.DEFAULT_GENERATOR) -> float:
    """The distance (m) at which the widest mask of the ``CALIBRATION_TOWERS`` calibration towers
    of ``group`` and ``generator`` reaches ``FILL`` of the way from the image centre to its border.

    Each tower is drawn at ``CALIBRATION_SIZE`` px from the box-fit distance of the largest box;
    a mask's reach from the centre scales as 1 / distance (the towers are small beside it), so the
    distance is that one times the widest reach over ``FILL``; rounded to the micrometre.
    """
    towers.GENERATORS.check(generator)
    scenes = [towers.sample_tower(group, towers.scene_rng(CALIBRATION_SEED, group, i), generator)
              for i in range(CALIBRATION_TOWERS)]
    d0 = max(render.fit_distance(*s.bounds(), margin=1.0) for s in scenes)
    renderer = render.Renderer(CALIBRATION_SIZE)
    try:
        reach = max(_reach(renderer.render(s, camera=_camera_at(s, CALIBRATION_SIZE, d0)).mask)
                    for s in scenes)
    finally:
        renderer.close()
    return round(d0 * reach / FILL, 6)


def _reach(mask: np.ndarray) -> float:
    """How far the mask reaches from the image centre, as a fraction of the half side."""
    ys, xs = np.nonzero(mask)
    half = mask.shape[0] / 2
    return float(max(np.abs(ys + 0.5 - half).max(), np.abs(xs + 0.5 - half).max()) / half)


def group_camera(scene: Scene, size: int, *, group: str | None = None,
                 generator: str = towers.DEFAULT_GENERATOR) -> CameraSpec:
    """The "group" camera for ``scene`` of ``group`` at ``size`` px: front-facing, centred on the
    scene's box, ``group_distance(group, generator)`` m away, fixed clip planes and ground."""
    if group is None:
        raise ValueError("the group camera needs the scene's group (group=...)")
    return _camera_at(scene, size, group_distance(group, generator))


def _camera_at(scene: Scene, size: int, distance: float) -> CameraSpec:
    """The fixed camera's direction, clip planes and ground, ``distance`` m from the box centre
    (an empty scene: the fixed camera itself)."""
    return render.camera_at(scene, size, distance if len(scene) else render.FIXED_DISTANCE)


def group_pixels_per_metre(group: str, size: int, generator: str = towers.DEFAULT_GENERATOR) -> float:
    """The group camera's image scale (px per m at the tower's centre) at ``size`` px."""
    focal = size / 2 / math.tan(math.radians(render.FOV_DEG) / 2)
    return focal / group_distance(group, generator)


def main(argv: list[str] | None = None) -> int:
    """Print ``CALIBRATED`` afresh (every group; the generators named, default both), as JSON."""
    import json
    import sys
    from concurrent.futures import ProcessPoolExecutor

    generators = (sys.argv[1:] if argv is None else argv) or ["dropper", "column"]
    groups = towers.SCENE_GROUPS
    with ProcessPoolExecutor() as pool:
        table = {gen: dict(zip(groups, pool.map(calibrate, groups, [gen] * len(groups)), strict=True))
                 for gen in generators}
    print(json.dumps(table, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
