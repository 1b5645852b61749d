"""Class activation maps (Zhou et al. 2016) of the stability classifier, figures and rerun logging.

For a GAP model with feature maps ``f[k]`` (``[K, h, w]``) and classifier weights ``W`` (``[2, K]``)
the CAM of class ``c`` is ``sum_k W[c, k] f[k]``, upsampled to the input size. The paper looks at the
*unstable* class (index ``UNSTABLE``) to see whether the model finds the weak spot of a tower; the
comparison with the optical flow of the collapse is in ``goalrl.vision.flow``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from goalrl.core.figures import pyplot, save_png
from goalrl.core.recording import (
    STEP,
    VISION_APP,
    VISION_CAM,
    VISION_IMAGE,
    VISION_LABEL,
    VISION_P_STABLE,
)
from goalrl.vision.data import TensorSplit
from goalrl.vision.models import UNSTABLE, GAPClassifier


@torch.no_grad()
def class_activation_maps(
    model: GAPClassifier, images: Tensor, class_idx: int = UNSTABLE, normalize: bool = True
) -> Tensor:
    """CAMs ``[B, H, W]`` (float32) of ``class_idx`` for images ``[B, C, H, W]`` in [0, 1].

    ``normalize``: min-max scale each map to [0, 1] (a constant map becomes all zeros);
    otherwise the raw class score density (its spatial mean is the class logit minus the bias).
    """
    if images.ndim != 4:
        raise ValueError(f"images must be [B, C, H, W], got shape {tuple(images.shape)}")
    model.eval()
    feats = model.feature_maps(images.float())
    weights = model.classifier.weight[class_idx]
    cams = torch.einsum("k,bkhw->bhw", weights, feats)[:, None]
    cams = F.interpolate(cams, size=images.shape[-2:], mode="bilinear", align_corners=False)[:, 0]
    return normalize_maps(cams) if normalize else cams


def normalize_maps(maps: Tensor) -> Tensor:
    """Min-max scale each ``[H, W]`` map of ``[B, H, W]`` to [0, 1]; constant maps become 0."""
    flat = maps.flatten(1)
    lo = flat.min(dim=1).values[:, None, None]
    span = (flat.max(dim=1).values - flat.min(dim=1).values)[:, None, None]
    return torch.where(span > 0, (maps - lo) / span.clamp_min(1e-12), torch.zeros_like(maps))


def heatmap_rgb(values: np.ndarray) -> np.ndarray:
    """A ``[H, W]`` map in [0, 1] as uint8 RGB ``[H, W, 3]`` through the 'jet' colormap."""
    from matplotlib import colormaps

    rgba = colormaps["jet"](np.clip(values, 0.0, 1.0))
    return (rgba[..., :3] * 255).round().astype(np.uint8)


def overlay(image: np.ndarray, cam: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """Blend a CAM heatmap over a uint8 image (``[H, W, 3]`` or ``[H, W]``); uint8 ``[H, W, 3]``."""
    rgb = image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=2)
    blend = (1 - alpha) * rgb.astype(np.float64) + alpha * heatmap_rgb(cam).astype(np.float64)
    return blend.round().astype(np.uint8)


def save_cam_figure(
    originals: Sequence[np.ndarray],
    cams: Sequence[np.ndarray],
    flows: Sequence[np.ndarray],
    path: Path,
    titles: Sequence[str] | None = None,
) -> None:
    """A figure with one row per example: original | CAM (unstable) | optical-flow magnitude."""
    plt = pyplot()

    n = len(originals)
    fig, axes = plt.subplots(n, 3, figsize=(7.5, 2.5 * n), squeeze=False)
    for i in range(n):
        flow = flows[i] / max(float(flows[i].max()), 1e-12)
        panels = [originals[i], overlay(originals[i], cams[i]), heatmap_rgb(flow)]
        for j, (ax, panel) in enumerate(zip(axes[i], panels, strict=True)):
            ax.imshow(panel, cmap="gray" if panel.ndim == 2 else None)
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(["original", "CAM (unstable)", "flow magnitude"][j], fontsize=9)
        if titles is not None:
            axes[i][0].set_ylabel(titles[i], fontsize=8)
    save_png(fig, path, dpi=110, bbox_inches="tight")


def to_hwc(image: Tensor) -> np.ndarray:
    """uint8 ``[C, H, W]`` tensor -> uint8 ``[H, W, 3]`` (a 1-channel mask is repeated); a
    two-view image (6 or 2 channels) -> its front and side images side by side, ``[H, 2W, 3]``."""
    if image.shape[0] in (2, 6):
        half = image.shape[0] // 2
        return np.concatenate([to_hwc(image[:half]), to_hwc(image[half:])], axis=1)
    arr = image.numpy().transpose(1, 2, 0)
    return np.repeat(arr, 3, axis=2) if arr.shape[2] == 1 else arr


def record_predictions(
    path: Path, model: GAPClassifier, split: TensorSplit, probs: np.ndarray, batch_size: int = 128
) -> None:
    """Log each test image, its unstable-class CAM and P(stable) to a rerun recording at ``path``.

    Entity paths: ``goalrl.core.recording.VISION_*`` (image, CAM overlay, P(stable), label text);
    the timeline ``step`` is the test image index. A two-view model's image is its front and side
    images side by side, its one CAM (over the rows and columns both share) over each.
    """
    import rerun as rr

    rec = rr.RecordingStream(VISION_APP)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec.save(str(path))
    for start in range(0, len(split), batch_size):
        batch = split.images[start : start + batch_size]
        cams = class_activation_maps(model, batch.float() / 255.0).numpy()
        for j, cam in enumerate(cams):
            image = to_hwc(batch[j])
            tiled = np.tile(cam, (1, image.shape[1] // cam.shape[1]))  # one per view
            _log_one(rec, start + j, image, tiled, split, float(probs[start + j]))
    rec.flush()
    rec.disconnect()


def _log_one(rec, i: int, image: np.ndarray, cam: np.ndarray, split: TensorSplit, p: float) -> None:
    import rerun as rr

    rec.set_time(STEP, sequence=i)
    rec.log(VISION_IMAGE, rr.Image(image))
    rec.log(VISION_CAM, rr.Image(overlay(image, cam)))
    rec.log(VISION_P_STABLE, rr.Scalars(p))
    truth = "stable" if int(split.labels[i]) == 1 else "unstable"
    rec.log(VISION_LABEL, rr.TextLog(f"{split.ids[i]} {split.groups[i]}: {truth}, P(stable)={p:.3f}"))
