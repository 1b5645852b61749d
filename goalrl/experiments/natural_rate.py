"""Natural-rate test sets: the stability models tested where labels come at the generator's own rate.

The recipes' datasets are balanced (even scene index stable, odd unstable; ``towers.jobs``), so a
majority guess scores 50 %. The paper's sets were not balanced. So the per-group recipes also test
their models on a second dataset of the same generator and camera drawn at the natural rate (the
first tower sampled is kept, ``GenerateConfig.natural_rate``), from another seed (``seed + 1``), and
report the accuracy there beside that set's majority baseline. No model trains on it, so both of
its splits are test scenes.

Folder: ``<data-root>/stability-<scale>-<generator>-natural-n<N>-s<seed + 1>`` (N per scale in
``NATURAL_PER_GROUP``, ``FINGERPRINT_PER_GROUP`` under ``--fingerprint``; the generator is the
recipe's ``--generator``). The recipes make it with ``goalrl.experiments.stability``'s
``ensure_natural_data``: ``--natural-data DIR`` uses a folder as it is, ``--no-natural`` skips it.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from goalrl.core.io import atomic_write_text
from goalrl.towers.sampling import DEFAULT_GENERATOR

NATURAL_PER_GROUP = {"smoke": 4, "default": 100, "paper": 400}
FINGERPRINT_PER_GROUP = 2  # natural-rate scenes per group under --fingerprint (one per split)
SEED_OFFSET = 1  # the natural set's seed is the recipe's dataset seed + this
EVAL_NAME = "eval_natural.json"

__all__ = ["FINGERPRINT_PER_GROUP", "NATURAL_PER_GROUP", "evaluate_natural", "natural_cells",
           "camera_suffix", "natural_folder", "natural_per_group", "pooled_majority"]


def natural_per_group(scale: str, fingerprint: bool = False) -> int:
    """Scenes per group of the natural-rate set of ``scale`` (``FINGERPRINT_PER_GROUP`` under
    ``--fingerprint``)."""
    return FINGERPRINT_PER_GROUP if fingerprint else NATURAL_PER_GROUP[scale]


def natural_folder(
    data_root: Path, scale: str, seed: int, generator: str = DEFAULT_GENERATOR, n: int | None = None,
    camera: str = "fixed",
) -> Path:
    """Where the natural-rate test set of ``scale`` and dataset ``seed`` lives (``n`` scenes per
    group; None: the scale's ``NATURAL_PER_GROUP``; ``camera``: ``-<camera>`` at the end but for
    the fixed camera, whose folders were named before the choice)."""
    n = NATURAL_PER_GROUP[scale] if n is None else n
    name = f"stability-{scale}-{generator}-natural-n{n}-s{seed + SEED_OFFSET}"
    return Path(data_root) / f"{name}{camera_suffix(camera)}"


def camera_suffix(camera: str) -> str:
    """``-<camera>`` for a dataset folder name, but ``""`` for the fixed camera (the camera of
    every recipe dataset made before the group camera, named before the choice)."""
    return "" if camera == "fixed" else f"-{camera}"


def evaluate_natural(run: Path, data: Path | None, groups: Sequence[str] | None) -> dict[str, Any] | None:
    """Accuracy of RUN's model on every scene of ``groups`` in the natural-rate set ``data``.

    The ``accuracy_report`` of ``goalrl.vision.predict`` (per group, with the majority baseline),
    also written to ``RUN/eval_natural.json``. None when ``data`` is None.
    """
    if data is None:
        return None
    from goalrl.vision.predict import accuracy_report, load_model, predict_proba

    loaded = load_model(run)
    split = _all_scenes(str(data), tuple(groups) if groups else None, loaded.image_size,
                        loaded.masks)
    report = accuracy_report(predict_proba(loaded.model, split.images), split)
    report.update({"data": str(data), "run": str(run), "splits": "train + test (no model saw them)"})
    atomic_write_text(Path(run) / EVAL_NAME, json.dumps(report, indent=2, sort_keys=True))
    return report


@functools.lru_cache(maxsize=4)
def _all_scenes(data: str, groups: tuple[str, ...] | None, image_size: int, masks: bool) -> Any:
    """Both splits of ``data`` as one ``TensorSplit`` (cached: several models read one set)."""
    import torch

    from goalrl.vision.data import TensorSplit, load_split

    parts = [load_split(data, split, groups, image_size, masks, progress=False)
             for split in ("train", "test")]
    return TensorSplit(torch.cat([p.images for p in parts]), torch.cat([p.labels for p in parts]),
                       [g for p in parts for g in p.groups], [i for p in parts for i in p.ids],
                       [r for p in parts for r in p.rows])


def natural_cells(report: dict[str, Any] | None, group: str | None = None) -> dict[str, float | None]:
    """``{"natural": accuracy %, "natural majority": baseline %}`` of one group (None: the whole set);
    '-' cells (None) without a report."""
    if report is None:
        return {"natural": None, "natural majority": None}
    if group is None:
        return {"natural": _pct(report["accuracy"]), "natural majority": _pct(pooled_majority(report))}
    return {"natural": _pct(report["accuracy_per_group"][group]),
            "natural majority": _pct(report["majority_baseline_per_group"][group])}


def pooled_majority(report: dict[str, Any]) -> float:
    """Accuracy of always guessing the more common label of all the scenes of an accuracy report
    (``goalrl.vision.predict.accuracy_report``), its groups pooled."""
    fracs, counts = report["stable_fraction_per_group"], report["n_per_group"]
    stable = sum(fracs[g] * counts[g] for g in fracs) / sum(counts.values())
    return max(stable, 1.0 - stable)


def _pct(x: float) -> float:
    return round(100.0 * x, 1)
