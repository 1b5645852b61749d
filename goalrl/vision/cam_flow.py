"""Does the CAM of the unstable class point where the collapse starts? Scores over a test split.

For every *unstable* test scene: the CAM of the unstable class (at the network's input size,
upsampled) and the optical-flow magnitude between the frame before and the frame after simulation
(``DIR/images/<id>.png`` and ``DIR/after/<id>.png``), both at ``analysis_size`` px. Agreement
scores (``goalrl.vision.flow.agreement``) are compared with chance baselines on the same flows:

- ``shuffled``: the CAM of another unstable scene (a random derangement) against this flow;
- ``centre``: a Gaussian bump at the image centre against this flow;
- ``mask``: the tower's own foreground mask, blurred, against this flow (a strong prior: flow can
  only be where blocks are, so this says how much of the CAM's score the silhouette alone explains).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from goalrl.towers.layout import after_path, image_path, load_image, read_index, select_rows
from goalrl.vision.cam import class_activation_maps
from goalrl.vision.flow import agreement, centre_prior, flow_magnitude, summarize
from goalrl.vision.predict import LoadedModel, predict_proba

MASK_BLUR_SIGMA = 0.03  # Gaussian blur of the mask prior, as a fraction of the image side


@dataclass
class CamFlowResult:
    """Per-image scores for each map (``"cam"``, ``"shuffled"``, ``"centre"``, ``"mask"``).

    ids: scene ids in order; p_stable: the model's P(stable) per image; examples: for the figure,
    per image the uint8 before frame ``[S, S, 3]``, CAM ``[S, S]`` in [0, 1] and flow ``[S, S]``.
    """

    ids: list[str]
    groups: list[str]
    p_stable: np.ndarray
    scores: dict[str, list[dict[str, float]]]
    examples: list[dict[str, Any]] = field(default_factory=list)

    def summary(self) -> dict[str, dict[str, float]]:
        """Mean and standard error of every score per map."""
        return {name: summarize(s) for name, s in self.scores.items()}


def unstable_test_rows(data_dir: Path, groups: list[str] | None, limit: int | None) -> list[dict]:
    """Index rows of unstable test scenes in ``groups``, at most ``limit`` (evenly over groups)."""
    rows = [r for r in select_rows(read_index(data_dir), "test", groups) if not r["stable"]]
    if limit is None or len(rows) <= limit:
        return rows
    by_group: dict[str, list[dict]] = {}
    for row in rows:
        by_group.setdefault(row["group"], []).append(row)
    per = max(1, limit // len(by_group))
    return [r for g in by_group.values() for r in g[:per]][:limit]


def analyze(
    loaded: LoadedModel,
    data_dir: Path | str,
    rng: np.random.Generator,
    groups: list[str] | None = None,
    analysis_size: int = 128,
    limit: int | None = None,
    flow_method: str = "dis",
    progress: bool = True,
) -> CamFlowResult:
    """Score CAM-vs-flow agreement on the unstable test scenes of ``data_dir`` (see module doc)."""
    if loaded.masks:
        raise ValueError("CAM/flow analysis needs a model trained on RGB images, not masks")
    data_dir = Path(data_dir)
    rows = unstable_test_rows(data_dir, groups, limit)
    if len(rows) < 2:
        raise ValueError(f"need at least 2 unstable test scenes in {data_dir}, found {len(rows)}")
    cams, flows, befores, masks, probs = [], [], [], [], []
    for row in tqdm(rows, desc="cam/flow", disable=not progress):
        before, after, mask = load_frames(data_dir, row, analysis_size)
        cam, p = _cam(loaded, data_dir, row, analysis_size)
        cams.append(cam)
        flows.append(flow_magnitude(before, after, method=flow_method))
        befores.append(before)
        masks.append(mask)
        probs.append(p)
    scores = _score_all(cams, flows, masks, rng)
    examples = [{"before": b, "cam": c, "flow": f} for b, c, f in zip(befores, cams, flows, strict=True)]
    return CamFlowResult([str(r["id"]) for r in rows], [r["group"] for r in rows],
                         np.asarray(probs), scores, examples)


def load_frames(data_dir: Path, row: dict, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Before and after RGB frames ``[S, S, 3]`` and the foreground mask ``[S, S]``, uint8, as
    ``goalrl.towers.layout.load_image`` reads them at ``size`` px (the training preprocessing)."""
    before = load_image(image_path(data_dir, row, mask=False), size, mask=False).transpose(1, 2, 0)
    after = load_image(after_path(data_dir, row), size, mask=False).transpose(1, 2, 0)
    mask = load_image(image_path(data_dir, row, mask=True), size, mask=True)[0]
    return np.ascontiguousarray(before), np.ascontiguousarray(after), mask


def _cam(loaded: LoadedModel, data_dir: Path, row: dict, size: int) -> tuple[np.ndarray, float]:
    """The unstable-class CAM at ``size`` px (in [0, 1]) and P(stable) for one scene."""
    x = torch.from_numpy(load_image(image_path(data_dir, row, False), loaded.image_size, False))
    x = x[None]
    p = float(predict_proba(loaded.model, x)[0])
    cam = class_activation_maps(loaded.model, x.float() / 255.0)[None]
    cam = F.interpolate(cam, size=(size, size), mode="bilinear", align_corners=False)[0, 0]
    return cam.clamp(0, 1).numpy(), p


def _score_all(
    cams: list[np.ndarray], flows: list[np.ndarray], masks: list[np.ndarray],
    rng: np.random.Generator,
) -> dict[str, list[dict[str, float]]]:
    """Agreement of each map with each image's flow: CAM, shuffled CAM, centre and mask priors."""
    n = len(cams)
    perm = _derangement(n, rng)
    size = cams[0].shape[0]
    centre = centre_prior(size, size)
    sigma = MASK_BLUR_SIGMA * size
    return {
        "cam": [agreement(cams[i], flows[i]) for i in range(n)],
        "shuffled": [agreement(cams[perm[i]], flows[i]) for i in range(n)],
        "centre": [agreement(centre, flows[i]) for i in range(n)],
        "mask": [agreement(cv2.GaussianBlur(masks[i].astype(np.float32) / 255.0, (0, 0), sigma),
                           flows[i]) for i in range(n)],
    }


def _derangement(n: int, rng: np.random.Generator) -> np.ndarray:
    """A random permutation of ``range(n)`` with no fixed point (n >= 2)."""
    while True:
        perm = rng.permutation(n)
        if not np.any(perm == np.arange(n)):
            return perm
