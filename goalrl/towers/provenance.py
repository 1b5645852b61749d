"""What the dataset writer records about a dataset: metadata.json (the config, the generator's
and the camera's constants, the label's definition), the folder it prepares, and the summary.

The writer (``goalrl.towers.writer``) is the only user; readers go through
``goalrl.towers.layout`` (``read_metadata``, ``config_from``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from goalrl import __version__
from goalrl.core.io import atomic_write_text
from goalrl.towers.jobs import GenerateConfig
from goalrl.towers.layout import (
    METADATA_NAME,
    SCHEMA_VERSION,
    SUBFOLDERS,
    dumps,
    is_temporary,
    read_metadata,
    remove_temporaries,
)

LABEL_DEFINITION = (
    "simulate `seconds` at `hz` with gravity and friction; stable (label 1) iff no block centre "
    "moved more than tau between t = 0 and the end (the paper's S, negated); tau is {tau} x the "
    "scene's smallest block dimension (per-row 'tau', m); the backend may stop early once the "
    "label is certain (per-row 'stop_reason')"
)


def metadata(config: GenerateConfig) -> dict[str, Any]:
    """The content of DIR/metadata.json for ``config``."""
    return {
        "schema_version": SCHEMA_VERSION,
        "goalrl_version": __version__,
        "seed": config.seed,
        "config": config.to_dict(),
        "generator": generator_params(config),
        "label": {"definition": label_definition(), "stable": 1, "unstable": 0},
        "balance": "natural rate" if config.natural_rate else "even index stable, odd unstable",
        "split": "fixed 50/50 per group from the seed (stratified by designated label)",
    }


def label_definition() -> str:
    from goalrl.backends import TAU_RELATIVE

    return LABEL_DEFINITION.format(tau=TAU_RELATIVE)


def generator_params(config: GenerateConfig) -> dict[str, Any]:
    """The constants behind ``config``'s towers and images: the blocks, the generator's own, the
    camera's (a column dataset with the fit camera records what datasets made before recorded)."""
    from goalrl.towers import dropper, render
    from goalrl.towers import sampling as towers

    params: dict[str, Any] = {
        "block_size_m": towers.BLOCK_SIZE,
        "nonuni_sigma": towers.NONUNI_SIGMA,
        "nonuni_delta": towers.NONUNI_DELTA,
        "camera_elevation_deg": render.ELEVATION_DEG,
        "camera_fov_deg": render.FOV_DEG,
        "wood_texture_seed": render.WOOD_TEXTURE_SEED,
    }
    if config.generator == "column":
        params.update(yaw_turn_prob=towers.YAW_TURN_PROB, offset_spread_m=towers.OFFSET_SPREAD,
                      depth_spread_m=towers.DEPTH_SPREAD)
    elif config.generator == "dropper":
        params.update(dropper_cell_m=dropper.RESOLUTION, dropper_support_patch_cells=dropper.SUPPORT_PATCH,
                      dropper_table_m=dropper.TABLE, dropper_orientations=dropper.ORIENTATIONS,
                      dropper_max_restarts=dropper.MAX_RESTARTS)
    if config.camera == "fit":
        params["frame_margin"] = render.FRAME_MARGIN
    elif config.camera == "fixed":
        params["camera_distance_m"] = render.FIXED_DISTANCE
    elif config.camera == "group":
        params.update(_group_scales(config))
    return json.loads(dumps(params))


def _group_scales(config: GenerateConfig) -> dict[str, Any]:
    """The group camera's distance (m) and image scale (px per m) of each of ``config``'s groups."""
    from goalrl.towers import framing

    groups = config.groups
    return {
        "camera_fill": framing.FILL,
        "camera_calibration_towers": framing.CALIBRATION_TOWERS,
        "camera_calibration_seed": framing.CALIBRATION_SEED,
        "camera_distance_m": {g: framing.group_distance(g, config.generator) for g in groups},
        "pixels_per_metre": {g: round(framing.group_pixels_per_metre(g, config.image_size,
                                                                     config.generator), 6)
                             for g in groups},
    }


def prepare_folder(root: Path, config: GenerateConfig) -> None:
    """Make ``root`` ready for ``config``: new, empty, or holding this very dataset (resume).

    ValueError (nothing written) for a file, a foreign non-empty folder, or a dataset made with
    another configuration. Removes temporaries left by a killed run; writes metadata.json.
    """
    want = metadata(config)
    if root.exists() and not root.is_dir():
        raise ValueError(f"{root} exists and is not a folder")
    meta_path = root / METADATA_NAME
    if meta_path.is_file():
        _check_same(root, read_metadata(root), want)
    elif root.is_dir() and any(p for p in root.iterdir() if not is_temporary(p)):
        raise ValueError(f"{root} is not empty and holds no goalrl dataset (no {METADATA_NAME})")
    remove_temporaries(root)
    if not meta_path.is_file():  # first, so a run killed right after still resumes
        atomic_write_text(meta_path, json.dumps(want, indent=2, sort_keys=True) + "\n")
    for sub in SUBFOLDERS:
        (root / sub).mkdir(parents=True, exist_ok=True)


def _check_same(root: Path, have: dict[str, Any], want: dict[str, Any]) -> None:
    if have == want:
        return
    from goalrl.towers.jobs import LEGACY

    had, wanted = ({**LEGACY, **m.get("config", {})} for m in (have, want))  # keys left out: legacy
    diffs = [f"{k}: {had.get(k)!r} != {v!r}" for k, v in wanted.items() if had.get(k) != v]
    diffs += [k for k in want if k != "config" and have.get(k) != want[k]]
    raise ValueError(
        f"{root} holds a dataset made with another configuration ({'; '.join(diffs)}); "
        "choose another folder or delete it"
    )


def summarize(config: GenerateConfig, rows: list[dict[str, Any]], version: str) -> dict[str, Any]:
    """Per group: scenes, stable scenes, towers sampled, and the natural stable rate.

    The natural rate is (stable towers sampled) / (towers sampled): every tower, kept or rejected,
    is a fair draw, so the ratio is a consistent estimate even under balancing rejection.
    """
    groups: dict[str, Any] = {}
    for g in config.groups:
        mine = [r for r in rows if r["group"] == g]
        attempts = sum(r["attempts"] for r in mine)
        stable_attempts = sum(r["stable_attempts"] for r in mine)
        groups[g] = {
            "scenes": len(mine),
            "stable": sum(bool(r["stable"]) for r in mine),
            "train": sum(r["split"] == "train" for r in mine),
            "towers_sampled": attempts,
            "natural_stable_rate": round(stable_attempts / attempts, 4) if attempts else None,
        }
    return {"goalrl_version": version, "seed": config.seed, "groups": groups}
