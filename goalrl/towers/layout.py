"""A tower dataset's provenance: metadata.json, folder checks, canonical JSON, summary, digest."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from goalrl import __version__
from goalrl.core.io import atomic_write_text
from goalrl.towers.jobs import GenerateConfig

SCHEMA_VERSION = 1
METADATA_NAME = "metadata.json"
SUBFOLDERS = ("images", "masks", "after", "records")
LABEL_DEFINITION = (
    "simulate `seconds` at `hz` with gravity and friction; stable (label 1) iff no block centre "
    "moved more than tau between t = 0 and the end (the paper's S, negated); tau is {tau} x the "
    "scene's smallest block dimension (per-row 'tau', m); the backend may stop early once the "
    "label is certain (per-row 'stop_reason')"
)


def dumps(obj: Any) -> str:
    """Canonical one-line JSON (sorted keys): the same object always gives the same bytes."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def metadata(config: GenerateConfig) -> dict[str, Any]:
    """The content of DIR/metadata.json for ``config``."""
    return {
        "schema_version": SCHEMA_VERSION,
        "goalrl_version": __version__,
        "seed": config.seed,
        "config": config.to_dict(),
        "generator": _generator_params(),
        "label": {"definition": _label_definition(), "stable": 1, "unstable": 0},
        "balance": "natural rate" if config.natural_rate else "even index stable, odd unstable",
        "split": "fixed 50/50 per group from the seed (stratified by designated label)",
    }


def config_from(meta: dict[str, Any]) -> GenerateConfig:
    """The GenerateConfig recorded in a metadata.json dict."""
    fields = dict(meta["config"])
    fields["groups"] = tuple(fields["groups"])
    return GenerateConfig(**fields)


def _label_definition() -> str:
    from goalrl.backends._monitor import TAU_RELATIVE

    return LABEL_DEFINITION.format(tau=TAU_RELATIVE)


def _generator_params() -> dict[str, Any]:
    from goalrl.towers import render
    from goalrl.towers import sampling as towers

    return json.loads(dumps({
        "block_size_m": towers.BLOCK_SIZE,
        "nonuni_sigma": towers.NONUNI_SIGMA,
        "nonuni_delta": towers.NONUNI_DELTA,
        "yaw_turn_prob": towers.YAW_TURN_PROB,
        "offset_spread_m": towers.OFFSET_SPREAD,
        "depth_spread_m": towers.DEPTH_SPREAD,
        "camera_elevation_deg": render.ELEVATION_DEG,
        "camera_fov_deg": render.FOV_DEG,
        "frame_margin": render.FRAME_MARGIN,
        "wood_texture_seed": render.WOOD_TEXTURE_SEED,
    }))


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
        _check_same(root, json.loads(meta_path.read_text()), want)
    elif root.is_dir() and any(p for p in root.iterdir() if not _is_temporary(p)):
        raise ValueError(f"{root} is not empty and holds no goalrl dataset (no {METADATA_NAME})")
    remove_temporaries(root)
    if not meta_path.is_file():  # first, so a run killed right after still resumes
        atomic_write_text(meta_path, json.dumps(want, indent=2, sort_keys=True) + "\n")
    for sub in SUBFOLDERS:
        (root / sub).mkdir(parents=True, exist_ok=True)


def _check_same(root: Path, have: dict[str, Any], want: dict[str, Any]) -> None:
    if have == want:
        return
    diffs = [
        f"{k}: {have.get('config', {}).get(k)!r} != {v!r}"
        for k, v in want["config"].items()
        if have.get("config", {}).get(k) != v
    ]
    diffs += [k for k in want if k != "config" and have.get(k) != want[k]]
    raise ValueError(
        f"{root} holds a dataset made with another configuration ({'; '.join(diffs)}); "
        "choose another folder or delete it"
    )


def _is_temporary(path: Path) -> bool:
    """Names made by goalrl.scene.atomic_write_*: ``.<name>.<random>.tmp``."""
    return path.name.startswith(".") and path.name.endswith(".tmp")


def remove_temporaries(root: Path) -> int:
    """Delete temporaries left in ``root`` and its subfolders by a killed run; return how many."""
    count = 0
    for folder in [root, *(root / s for s in SUBFOLDERS)]:
        if folder.is_dir():
            for p in folder.iterdir():
                if _is_temporary(p) and p.is_file():
                    p.unlink()
                    count += 1
    return count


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


def dataset_digest(root: str | Path) -> str:
    """SHA-256 over every file's relative path and bytes (sorted): equal digests, equal datasets."""
    root = Path(root)
    h = hashlib.sha256()
    for p in sorted(q for q in root.rglob("*") if q.is_file()):
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()
