"""Evaluate a trained stability classifier; load it back; predict P(stable) for image files.

A run folder RUN holds ``model.pt`` (state dict, the full ``TrainConfig``, seed, goalrl version,
history) written by ``goalrl.vision.train``. ``eval.json`` (written by ``evaluate_run``) holds
``accuracy`` and ``accuracy_per_group`` (group -> accuracy on its test split) plus counts and the
majority-class baseline per group, so an accuracy can be read against what guessing would give.

A two-view run (``TrainConfig.views`` front,side) reads each scene's front image and its side view
stacked as channels: its checkpoint's config names the views and the side dataset it was trained
with, which ``evaluate_run`` reads unless given another (``side_data``: the side view of the
dataset evaluated on); ``predict_images`` takes the side images beside the front ones.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from goalrl import __version__
from goalrl.core.checkpoints import CheckpointError, load_checkpoint, require
from goalrl.core.io import atomic_write_text
from goalrl.towers.layout import load_image
from goalrl.vision.config import VIEWS
from goalrl.vision.data import TensorSplit, load_split
from goalrl.vision.models import STABLE, GAPClassifier, input_channels, make_model

CHECKPOINT_NAME = "model.pt"
EVAL_NAME = "eval.json"


@dataclass
class LoadedModel:
    """A trained model in eval mode plus what is needed to feed it like in training.

    config: the ``TrainConfig`` as a dict (``image_size``, ``masks``, ``model``, ``seed``, ...).
    """

    model: GAPClassifier
    config: dict[str, Any]
    checkpoint: dict[str, Any]

    @property
    def image_size(self) -> int:
        return int(self.config["image_size"])

    @property
    def masks(self) -> bool:
        return bool(self.config["masks"])

    @property
    def views(self) -> list[str]:
        """The images the model reads: ``["front"]`` or ``["front", "side"]``."""
        return list(self.config.get("views", VIEWS[0]))

    @property
    def side_data(self) -> str | None:
        """The side dataset the model was trained with (None: a front-only model)."""
        side = self.config.get("side_data")
        return None if side is None else str(side)


def load_model(run_dir: Path | str) -> LoadedModel:
    """Load ``RUN/model.pt`` (CPU, eval mode). FileNotFoundError if the run has no checkpoint.

    The file is read as data (``weights_only=True``, ``goalrl.core.checkpoints``): a planted
    pickle, a truncated or garbage file is a ``CheckpointError`` naming it, and nothing runs.
    """
    path = Path(run_dir) / CHECKPOINT_NAME
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    ckpt = load_checkpoint(path, ("config", "state_dict"))
    config = require(path, ckpt["config"], "config", dict)
    require(path, ckpt["state_dict"], "state_dict", dict)
    for key, kind in (("model", str), ("masks", bool), ("image_size", int)):
        if key not in config:
            raise CheckpointError(path, f"no {key!r} in its config")
        require(path, config[key], f"config[{key!r}]", kind)
    if config.get("views", VIEWS[0]) not in VIEWS:
        raise CheckpointError(path, f"its config's views {config['views']!r} are not front or "
                                    "front,side")
    try:
        model = make_model(config["model"], in_channels=1 if config["masks"] else 3,
                           views=len(config.get("views", VIEWS[0])))
        model.load_state_dict(ckpt["state_dict"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(path, f"its config or state_dict does not make a "
                                    f"{config['model']!r} model: {type(exc).__name__}") from None
    model.eval()
    return LoadedModel(model=model, config=config, checkpoint=ckpt)


@torch.no_grad()
def predict_proba(model: GAPClassifier, images: Tensor, batch_size: int = 256) -> np.ndarray:
    """P(stable), float64 ``[N]``, for uint8 images ``[N, C, H, W]`` (model put in eval mode);
    ValueError when ``C`` is not what the model reads (e.g. front images for a two-view model)."""
    wanted = input_channels(model)
    if images.ndim != 4 or (wanted is not None and images.shape[1] != wanted):
        raise ValueError(f"the model reads {wanted}-channel images, got images of shape "
                         f"{tuple(images.shape)} (a two-view model reads the front and side images "
                         "stacked: 6 channels, 2 for masks)")
    model.eval()
    out = []
    for start in range(0, images.shape[0], batch_size):
        batch = images[start : start + batch_size].to(next(model.parameters()).device).float() / 255.0
        out.append(torch.softmax(model(batch), dim=1)[:, STABLE].double().cpu())
    return torch.cat(out).numpy() if out else np.zeros(0)


def predict_images(
    run_dir: Path | str, image_paths: Sequence[Path | str], masks: bool | None = None,
    side_paths: Sequence[Path | str] | None = None,
) -> np.ndarray:
    """P(stable), float64 ``[len(image_paths)]``, for image files, preprocessed as in training.

    ``masks``: whether the files are foreground masks; None takes the run's setting. A value that
    contradicts the run (e.g. RGB files for a mask-trained model) is a ValueError.
    ``side_paths``: a two-view run's side image of each scene, in the order of ``image_paths``
    (ValueError without them, or with them for a front-only run).
    """
    loaded = load_model(run_dir)
    if masks is not None and masks != loaded.masks:
        trained = "foreground masks" if loaded.masks else "RGB images"
        raise ValueError(f"model in {run_dir} was trained on {trained}; got masks={masks}")
    two = loaded.views == VIEWS[1]
    if two and side_paths is None:
        raise ValueError(f"model in {run_dir} reads the front and side views; give side_paths, "
                         "one side image per front image")
    if not two and side_paths is not None:
        raise ValueError(f"model in {run_dir} reads the front view only; side_paths are for a "
                         "model trained with --views front,side")
    if side_paths is not None and len(side_paths) != len(image_paths):
        raise ValueError(f"got {len(image_paths)} front and {len(side_paths)} side images; give "
                         "one side image per front image")
    arrays = [load_image(p, loaded.image_size, loaded.masks) for p in image_paths]
    if side_paths is not None:
        arrays = [np.concatenate([a, load_image(q, loaded.image_size, loaded.masks)])
                  for a, q in zip(arrays, side_paths, strict=True)]
    if not arrays:
        return np.zeros(0)
    return predict_proba(loaded.model, torch.from_numpy(np.stack(arrays)))


def accuracy_report(probs: np.ndarray, split: TensorSplit) -> dict[str, Any]:
    """``accuracy``, ``accuracy_per_group``, counts, stable fraction and majority baseline."""
    labels = split.labels.numpy()
    correct = (probs >= 0.5).astype(np.int64) == labels
    groups = np.asarray(split.groups)
    per_group: dict[str, float] = {}
    counts: dict[str, int] = {}
    stable_frac: dict[str, float] = {}
    for group in dict.fromkeys(split.groups):
        sel = groups == group
        per_group[group] = float(correct[sel].mean())
        counts[group] = int(sel.sum())
        stable_frac[group] = float(labels[sel].mean())
    return {
        "accuracy": float(correct.mean()),
        "accuracy_per_group": per_group,
        "n": int(labels.size),
        "n_per_group": counts,
        "stable_fraction_per_group": stable_frac,
        "majority_baseline_per_group": {g: max(f, 1 - f) for g, f in stable_frac.items()},
    }


def run_split(
    loaded: LoadedModel, data_dir: Path | str, split: str, groups: Sequence[str] | None,
    side_data: Path | str | None = None, progress: bool = True,
) -> TensorSplit:
    """``split`` of ``groups`` of DIR as ``loaded`` reads it: with each scene's side image for a
    two-view model (from ``side_data``, None: the side dataset it was trained with)."""
    side = _side_for(loaded, side_data)
    return load_split(data_dir, split, groups, loaded.image_size, loaded.masks, progress,
                      side_dir=side)


def _side_for(loaded: LoadedModel, side_data: Path | str | None) -> Path | str | None:
    if loaded.views == VIEWS[0]:
        if side_data is not None:
            raise ValueError("this model reads the front view only; --side-data is for a model "
                             "trained with --views front,side")
        return None
    if side_data is None and loaded.side_data is None:
        raise ValueError("this two-view model's config names no side dataset; give --side-data")
    return loaded.side_data if side_data is None else side_data


def evaluate_run(
    run_dir: Path | str,
    data_dir: Path | str,
    groups: Sequence[str] | None = None,
    record: Path | str | None = None,
    progress: bool = True,
    side_data: Path | str | None = None,
) -> dict[str, Any]:
    """Evaluate RUN on the test split of ``groups`` (None = the run's test groups) of DIR.

    Writes and returns ``RUN/eval.json``. ``record``: also log every test image, its CAM of the
    unstable class and P(stable) to a rerun recording at that path. ``side_data``: a two-view
    run's side view of DIR (None: the one it was trained with); the report then names its
    ``views`` and ``side_data``.
    """
    loaded = load_model(run_dir)
    if groups is None:
        groups = loaded.config.get("test_groups")
    split = run_split(loaded, data_dir, "test", groups, side_data, progress)
    probs = predict_proba(loaded.model, split.images)
    report = accuracy_report(probs, split)
    report.update(
        {"data": str(data_dir), "run": str(run_dir), "goalrl_version": __version__,
         "model": loaded.config["model"], "masks": loaded.masks, "image_size": loaded.image_size}
    )
    if loaded.views != VIEWS[0]:
        report.update({"views": loaded.views, "side_data": str(_side_for(loaded, side_data))})
    if record is not None:
        from goalrl.vision.cam import record_predictions

        record_predictions(Path(record), loaded.model, split, probs)
        report["record"] = str(record)
    atomic_write_text(Path(run_dir) / EVAL_NAME, json.dumps(report, indent=2, sort_keys=True))
    return report
