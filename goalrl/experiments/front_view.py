"""The front-view ceiling of a 3D group: 100 % minus the share of its towers that fall only in depth.

The camera looks along depth (y). A 3D tower that falls only in depth, i.e. one that stands when
pybullet locks every block to the image plane (``PyBulletBackend(planar_lock=True)``: no motion
along y, rotation about y only), shows its fall in the image plane no more than a stable tower
does. The ceiling of a split of ``n`` scenes is ``1 - depth_only / n``: the share of towers that
are stable or fall with some in-plane motion. Despite the name it is not a bound on what a reader
of the front image can reach: the camera shows some depth (it looks down at 12 degrees, so top
faces show, and perspective and occlusion tell depth too), and committed models beat it (4B-3D-NonUni
73.6 % RGB against 72.4 % in results/stability_generalization; 4B-3D-Uni 87.5 % against 77.1 % in
results/views-data). 2D groups have no depth motion, so they have no ceiling ('-').

Each unstable scene is simulated once more from its record (``DIR/records/<id>.json``) with the
dataset's own seconds and rate; results are cached in ``<runs>/front_view/<dataset>.json``, keyed
by the sha256 of the dataset's index, so the recipes of one dataset share one pass.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from goalrl.core.io import atomic_write_text
from goalrl.experiments.cells import run_cells
from goalrl.towers.layout import config_from, index_path, read_index, read_metadata

CACHE_FOLDER = "front_view"

__all__ = ["ceiling_cell", "ceiling_percent", "front_view_ceilings"]


@dataclass(frozen=True)
class GroupCell:
    """One group's unstable scenes of one dataset, to be simulated with the plane locked."""

    data: str
    group: str
    scene_ids: tuple[str, ...]
    n: int


def front_view_ceilings(
    data: Path, groups: Sequence[str], runs: Path, splits: Sequence[str] = ("test",),
    workers: int = 1, executor: str = "local", reuse: bool = True,
) -> dict[str, dict[str, Any]]:
    """Per 3D group of ``groups``: ``n``, ``unstable``, ``depth_only`` and ``ceiling`` (fraction)
    on ``splits`` of ``data``; 2D groups are left out. ``reuse=False`` (``--fingerprint``)
    simulates every group again, whatever the cache holds."""
    cache = Path(runs) / CACHE_FOLDER / f"{Path(data).name}-{'-'.join(splits)}.json"
    digest = hashlib.sha256(index_path(data).read_bytes()).hexdigest()
    known = _read_cache(cache, digest) if reuse else {}
    rows = [r for r in read_index(data) if r["split"] in splits]
    todo = [_cell(data, g, rows) for g in groups if "-3D-" in g and g not in known]
    for cell, counted in zip(todo, run_cells(ceiling_cell, todo, workers=workers,
                                             executor=executor), strict=True):
        known[cell.group] = counted
    atomic_write_text(cache, json.dumps({"index_sha256": digest, "groups": known}, indent=1,
                                        sort_keys=True))
    return {g: known[g] for g in groups if g in known}


def _cell(data: Path, group: str, rows: list[dict[str, Any]]) -> GroupCell:
    mine = [r for r in rows if r["group"] == group]
    unstable = tuple(str(r["id"]) for r in mine if not r["stable"])
    return GroupCell(str(data), group, unstable, len(mine))


def _read_cache(path: Path, digest: str) -> dict[str, dict[str, Any]]:
    if not path.is_file():
        return {}
    cached = json.loads(path.read_text())
    return dict(cached["groups"]) if cached.get("index_sha256") == digest else {}


def ceiling_cell(cell: GroupCell) -> dict[str, Any]:
    """Simulate the cell's unstable scenes with the plane locked; count those that stand."""
    from goalrl.backends import make_backend
    from goalrl.scene import Scene
    from goalrl.towers.layout import read_record

    config = config_from(read_metadata(cell.data))
    locked = make_backend("pybullet", planar_lock=True)  # 3D groups are pybullet's
    depth_only = 0
    for scene_id in cell.scene_ids:
        scene = Scene.from_dict(read_record(cell.data, scene_id))
        depth_only += bool(locked.check_stability(scene, seconds=config.seconds, hz=config.hz).stable)
    return {"n": cell.n, "unstable": len(cell.scene_ids), "depth_only": depth_only,
            "ceiling": round(1.0 - depth_only / cell.n, 4) if cell.n else None}


def ceiling_percent(ceilings: dict[str, dict[str, Any]], group: str) -> float | None:
    """The group's ceiling in percent (None for a 2D group or a group not measured)."""
    ceiling = ceilings.get(group, {}).get("ceiling")
    return None if ceiling is None else round(100.0 * ceiling, 1)
