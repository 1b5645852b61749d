"""Fit the visual stability classifier: config -> seed -> data -> model -> loop -> checkpoint -> eval.

``fit(TrainConfig(...))`` writes to RUN (``config.out``): ``model.pt`` (state dict, config, seed,
goalrl version, history), ``config.json``, ``history.json``, ``learning_curve.png`` and
``eval.json`` (test accuracy per group, see ``goalrl.vision.predict``). The reported model is the
one after the last epoch: the test split never selects a checkpoint.

Augmentation keeps the physics intact: a horizontal flip (gravity is symmetric about the vertical
axis), a shift of a few pixels (a camera move) and, for RGB only, small brightness/contrast changes.
No vertical flips or rotations: they would change which way is down.

A two-view model (``views`` front,side, ``side_data``) reads each scene's front and side images
stacked as channels (6, or 2 for masks): the side view is drawn at the front camera's scale and
elevation (``goalrl data view --azimuth 90 --own-scale``), so an image row is the same height in
both and the first convolution already compares a block's extent across (front) and in depth
(side) at each height. Augmentation moves both images together: one shift (the rows stay
aligned) and one flip, which mirrors the front image in x and the side image in y (each a view of
a mirrored tower, as stable as the tower), one brightness/contrast change for both.
"""

from __future__ import annotations

import io
import json
import time
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor
from tqdm import tqdm

from goalrl import __version__
from goalrl.core.checkpoints import plain
from goalrl.core.devices import resolve_device
from goalrl.core.figures import CurveStyle, Panel, plot_learning_curve
from goalrl.core.io import atomic_write_bytes, atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.core.threads import set_threads
from goalrl.vision.config import TrainConfig
from goalrl.vision.data import TensorSplit, load_split
from goalrl.vision.models import GAPClassifier, count_parameters, make_model
from goalrl.vision.predict import (
    CHECKPOINT_NAME,
    accuracy_report,
    evaluate_run,
    load_model,
    predict_images,
    predict_proba,
)

PROVENANCE_NAME = "provenance.json"
# load_model / predict_images live in goalrl.vision.predict; re-exported for callers of this module.
__all__ = [
    "TrainConfig", "augment", "fit", "load_model", "predict_images", "save_run", "train_epoch",
]


def augment(images: Tensor, gen: torch.Generator, masks: bool, max_shift: int) -> Tensor:
    """Physics-preserving augmentation of uint8 ``[B, C, H, W]``; returns float in [0, 1]."""
    x = images.float() / 255.0
    b = x.shape[0]
    flip = torch.rand(b, generator=gen) < 0.5
    x[flip] = x[flip].flip(-1)
    if max_shift > 0:
        x = _random_shift(x, gen, max_shift)
    if not masks:
        brightness = (torch.rand(b, 1, 1, 1, generator=gen) - 0.5) * 0.2
        contrast = 1.0 + (torch.rand(b, 1, 1, 1, generator=gen) - 0.5) * 0.2
        mean = x.mean(dim=(1, 2, 3), keepdim=True)
        x = ((x - mean) * contrast + mean + brightness).clamp(0.0, 1.0)
    return x


def _random_shift(x: Tensor, gen: torch.Generator, max_shift: int) -> Tensor:
    """Shift each image by up to ``max_shift`` px in x and y (edge pixels repeated)."""
    h, w = x.shape[-2:]
    padded = F.pad(x, (max_shift,) * 4, mode="replicate")
    offsets = torch.randint(0, 2 * max_shift + 1, (x.shape[0], 2), generator=gen)
    return torch.stack(
        [padded[i, :, dy : dy + h, dx : dx + w] for i, (dy, dx) in enumerate(offsets.tolist())]
    )


def train_epoch(
    model: GAPClassifier,
    opt: torch.optim.Optimizer,
    sched: torch.optim.lr_scheduler.LRScheduler,
    split: TensorSplit,
    cfg: TrainConfig,
    gen: torch.Generator,
) -> tuple[float, float]:
    """One pass over ``split`` in a seeded random order; returns (mean loss, accuracy)."""
    model.train()
    order = torch.randperm(len(split), generator=gen)
    total_loss, total_correct = 0.0, 0
    for start in range(0, len(split), cfg.batch_size):
        idx = order[start : start + cfg.batch_size]
        x = split.images[idx]
        x = augment(x, gen, cfg.masks, cfg.max_shift) if cfg.augment else x.float() / 255.0
        device = next(model.parameters()).device  # augmentation draws from the CPU generator first
        x, y = x.to(device), split.labels[idx].to(device)
        logits = model(x)
        loss = F.cross_entropy(logits, y)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        total_loss += loss.item() * len(idx)
        total_correct += int((logits.argmax(1) == y).sum())
    return total_loss / len(split), total_correct / len(split)


def make_optimizer(
    model: GAPClassifier, cfg: TrainConfig, steps: int
) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LRScheduler]:
    """AdamW with a one-cycle schedule over ``steps`` optimiser steps."""
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=cfg.lr, total_steps=max(steps, 1), pct_start=0.15
    )
    return opt, sched


def fit(cfg: TrainConfig) -> dict[str, Any]:
    """Train per ``cfg``, write the run folder, return the test evaluation (``eval.json``)."""
    cfg.validate()
    set_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    train = load_split(
        cfg.data, "train", cfg.train_groups, cfg.image_size, cfg.masks, cfg.progress,
        per_group=cfg.train_per_group, side_dir=cfg.side_data,
    )
    test = load_split(cfg.data, "test", cfg.test_groups, cfg.image_size, cfg.masks, cfg.progress,
                      side_dir=cfg.side_data)
    device = resolve_device(cfg.device)
    model = make_model(cfg.model, in_channels=1 if cfg.masks else 3, views=len(cfg.views)).to(device)
    steps_per_epoch = -(-len(train) // cfg.batch_size)
    opt, sched = make_optimizer(model, cfg, cfg.epochs * steps_per_epoch)
    history: list[dict[str, float]] = []
    start = time.perf_counter()
    bar = tqdm(range(1, cfg.epochs + 1), desc=f"train {cfg.model}", disable=not cfg.progress)
    for epoch in bar:
        loss, acc = train_epoch(model, opt, sched, train, cfg, gen)
        row = {"epoch": epoch, "train_loss": loss, "train_accuracy": acc}
        if epoch % cfg.eval_every == 0 or epoch == cfg.epochs:
            row["test_accuracy"] = accuracy_report(predict_proba(model, test.images), test)["accuracy"]
        row["elapsed_s"] = time.perf_counter() - start
        history.append(row)
        bar.set_postfix(loss=f"{loss:.3f}", test=f"{row.get('test_accuracy', float('nan')):.3f}")
    save_run(Path(cfg.out), model, cfg, history, n_train=len(train))
    return evaluate_run(cfg.out, cfg.data, cfg.test_groups, progress=cfg.progress)


def save_run(
    run: Path, model: GAPClassifier, cfg: TrainConfig, history: list[dict[str, float]], n_train: int
) -> None:
    """Write model.pt, config.json, history.json, provenance.json (git state and the code that
    ran: run reuse checks it) and learning_curve.png into ``run`` atomically."""
    ckpt = {
        "state_dict": model.state_dict(),
        **plain({  # tensors and plain values only: model.pt is read back with weights_only=True
            "config": cfg.to_dict(),  # a front-only run's as before the side view
            "seed": cfg.seed,
            "goalrl_version": __version__,
            "n_parameters": count_parameters(model),
            "n_train": n_train,
            "history": history,
            "class_names": ["unstable", "stable"],
        }),
    }
    buf = io.BytesIO()
    torch.save(ckpt, buf)
    atomic_write_bytes(run / CHECKPOINT_NAME, buf.getvalue())
    atomic_write_text(run / "config.json", json.dumps(cfg.to_dict(), indent=2, sort_keys=True))
    atomic_write_text(run / "history.json", json.dumps(history, indent=2))
    atomic_write_text(run / PROVENANCE_NAME, json.dumps(provenance(cells=False), indent=2, sort_keys=True))
    plot_learning_curve(
        history, run / "learning_curve.png", title=f"{cfg.model} on {cfg.data}", x="epoch",
        xlabel="epoch", style=CurveStyle(width=4.5, title_size=9, savefig={"bbox_inches": "tight"}),
        panels=[Panel({"train_loss": "train loss"}), Panel(
            {"train_accuracy": "train (augmented)", "test_accuracy": "test"}, ylabel="accuracy")])
