"""The training configuration of the stability classifier (no torch import: the CLI reads it)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

MAX_IMAGE_SIZE = 800  # px: goalrl.towers.render.MAX_IMAGE_SIZE, the largest image a dataset holds
REUSE_IGNORES = ("progress", "device")  # how a run was shown and where it ran, not what it trained
VIEWS = (["front"], ["front", "side"])  # the images a model may read, in channel order
# fields that ``to_dict`` leaves out at these values: a front-only run keeps the config.json and
# model.pt bytes it had before the side view existed (and an older finished run is reused)
NEW_DEFAULTS: dict[str, Any] = {"views": ["front"], "side_data": None}


@dataclass
class TrainConfig:
    """Everything a training run depends on (stored in the checkpoint)."""

    data: str
    """dataset folder written by `goalrl data generate`"""
    out: str
    """run folder to write (model.pt, eval.json, learning_curve.png, ...)"""
    model: str = "vgg"
    """architecture: vgg | resnet"""
    train_groups: list[str] | None = None
    """scene groups to train on (None: all groups in the dataset)"""
    test_groups: list[str] | None = None
    """scene groups to test on (None: all groups in the dataset)"""
    train_per_group: int | None = None
    """use only the first this many training scenes of each group (None: all)"""
    epochs: int = 20
    """passes over the training split"""
    batch_size: int = 64
    """images per optimiser step"""
    lr: float = 3e-3
    """peak learning rate of AdamW (one-cycle schedule: warm-up then cosine decay)"""
    weight_decay: float = 5e-4
    """AdamW decoupled weight decay"""
    image_size: int = 64
    """images are resized to image_size x image_size pixels (16 to 800, the largest render; the
    train and test images must fit in 16 GiB as uint8)"""
    masks: bool = False
    """train on the foreground masks (1 channel) instead of RGB"""
    augment: bool = True
    """physics-preserving augmentation (flip, shift, brightness/contrast)"""
    max_shift: int = 2
    """largest augmentation shift in pixels (>= 0)"""
    seed: int = 0
    """seeds model init, shuffling and augmentation"""
    threads: int = 1
    """torch CPU threads (1 is fastest on a shared 2-core machine)"""
    device: str = "auto"
    """where the model and the batches live: auto (cuda when available), cpu, cuda"""
    eval_every: int = 1
    """evaluate the test split every this many epochs (learning curve only)"""
    progress: bool = True
    """show progress bars"""
    extra: dict[str, Any] = field(default_factory=dict)
    """free-form provenance from the caller (e.g. the recipe and scale)"""
    views: list[str] = field(default_factory=lambda: ["front"])
    """images the model reads, stacked as channels: front (--data's), or front,side (and each
    scene's image in --side-data: 6 input channels, or 2 with --masks)"""
    side_data: str | None = None
    """the side view of --data, read with --views front,side (goalrl data view DATA --out DIR
    --azimuth 90 --own-scale: the same scenes at the same scale and elevation)"""

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        """Build from a dict; unknown keys are an error."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown TrainConfig keys: {unknown}")
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """The config as plain values (config.json, the checkpoint's), without the fields at their
        ``NEW_DEFAULTS`` value."""
        return {k: v for k, v in asdict(self).items()
                if k not in NEW_DEFAULTS or v != NEW_DEFAULTS[k]}

    def finished_in(self, run: str | Path) -> bool:
        """Whether ``run`` holds a finished run (model.pt, config.json) of this same config;
        ``REUSE_IGNORES`` are left out of the comparison."""
        run = Path(run)
        if not (run / "model.pt").is_file() or not (run / "config.json").is_file():
            return False
        old = json.loads((run / "config.json").read_text())
        return _kept(old) == _kept(json.loads(json.dumps(self.to_dict())))


    def validate(self) -> None:
        """Raise ValueError on out-of-range settings."""
        if self.train_per_group is not None and self.train_per_group < 1:
            raise ValueError(f"train_per_group must be >= 1, got {self.train_per_group}")
        if Path(self.out).exists() and not Path(self.out).is_dir():
            raise ValueError(f"--out {self.out} exists and is not a folder")
        for name in ("epochs", "batch_size", "image_size", "threads", "eval_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.image_size < 16:
            raise ValueError(f"image_size must be >= 16 px, got {self.image_size}")
        if self.image_size > MAX_IMAGE_SIZE:
            raise ValueError(f"image_size must be <= {MAX_IMAGE_SIZE} px (the largest render), "
                             f"got {self.image_size}")
        if self.max_shift < 0:
            raise ValueError(f"max_shift must be >= 0, got {self.max_shift}")
        self._validate_views()
        from goalrl.core.devices import check_device
        from goalrl.vision.registry import MODELS

        check_device(self.device)

        MODELS.check(self.model)


    def _validate_views(self) -> None:
        if self.views not in VIEWS:
            shown = "all" if self.views is None else ",".join(self.views)
            raise ValueError(f"views must be front or front,side, got {shown}")
        if "side" in self.views and self.side_data is None:
            raise ValueError(f"--views front,side needs --side-data DIR, the side view of --data "
                             f"(goalrl data view {self.data} --out DIR --azimuth 90 --own-scale)")
        if "side" not in self.views and self.side_data is not None:
            raise ValueError("--side-data is read only with --views front,side (got --views front)")


def _kept(config: dict[str, Any]) -> dict[str, Any]:
    """What reuse compares: ``REUSE_IGNORES`` and the ``NEW_DEFAULTS`` at their value left out
    (a config written with them or without them is the same config)."""
    return {k: v for k, v in config.items() if k not in REUSE_IGNORES
            and (k not in NEW_DEFAULTS or v != NEW_DEFAULTS[k])}
