"""Optical flow of a tower's collapse and its agreement with a class activation map.

The paper uses the optical-flow magnitude between the frame before simulation and the one after as
a coarse ground truth of where the structure is weak (the collapse starts there), and looks at how
well the CAM of the unstable class matches it. Here flow is OpenCV's DIS (or Farneback) on grey
frames; agreement is the Pearson correlation of the two maps and the overlap (intersection over
union) of their top ``fraction`` pixels. Chance baselines: the same scores for a CAM paired with
another image's flow (shuffled pairing), and for fixed priors (image centre, tower foreground).
"""

from __future__ import annotations

import cv2
import numpy as np

TOP_FRACTION = 0.2  # share of pixels in a map's "top region"


def flow_magnitude(before: np.ndarray, after: np.ndarray, method: str = "dis") -> np.ndarray:
    """Per-pixel optical-flow magnitude (px) from ``before`` to ``after``, float32 ``[H, W]``.

    Frames are uint8 ``[H, W, 3]`` RGB or ``[H, W]`` grey of the same size. ``method``: "dis"
    (OpenCV DIS, medium preset) or "farneback".
    """
    if before.shape != after.shape:
        raise ValueError(f"frames differ in shape: {before.shape} vs {after.shape}")
    g0, g1 = _grey(before), _grey(after)
    if method == "dis":
        preset = cv2.DISOPTICAL_FLOW_PRESET_MEDIUM
        dis = cv2.DISOpticalFlow_create(preset)  # type: ignore[attr-defined]
        flow = dis.calc(g0, g1, None)
    elif method == "farneback":
        flow = cv2.calcOpticalFlowFarneback(g0, g1, None, 0.5, 3, 15, 3, 5, 1.2, 0)
    else:
        raise ValueError(f"unknown flow method {method!r}; choose 'dis' or 'farneback'")
    return np.linalg.norm(flow, axis=2).astype(np.float32)


def _grey(frame: np.ndarray) -> np.ndarray:
    if frame.dtype != np.uint8:
        raise ValueError(f"frames must be uint8, got {frame.dtype}")
    return cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY) if frame.ndim == 3 else frame


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of two maps of one shape; 0.0 where either map is constant."""
    x, y = a.ravel().astype(np.float64), b.ravel().astype(np.float64)
    x, y = x - x.mean(), y - y.mean()
    denom = float(np.sqrt((x * x).sum() * (y * y).sum()))
    return float((x * y).sum() / denom) if denom > 0 else 0.0


def top_region(values: np.ndarray, fraction: float = TOP_FRACTION) -> np.ndarray:
    """Boolean mask of the ``fraction`` highest-valued pixels (ties broken by position)."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    flat = values.ravel()
    k = max(1, int(round(fraction * flat.size)))
    mask = np.zeros(flat.size, dtype=bool)
    mask[np.argsort(-flat, kind="stable")[:k]] = True
    return mask.reshape(values.shape)


def top_overlap(a: np.ndarray, b: np.ndarray, fraction: float = TOP_FRACTION) -> float:
    """Intersection over union of the top-``fraction`` regions of two maps.

    Two independent random maps give ``fraction / (2 - fraction)`` on average (0.111 at 20%).
    """
    ra, rb = top_region(a, fraction), top_region(b, fraction)
    return float((ra & rb).sum() / (ra | rb).sum())


def agreement(saliency: np.ndarray, flow: np.ndarray) -> dict[str, float]:
    """``{"pearson": ..., "top_iou": ...}`` between a saliency map and a flow magnitude map."""
    if saliency.shape != flow.shape:
        raise ValueError(f"maps differ in shape: {saliency.shape} vs {flow.shape}")
    return {"pearson": pearson(saliency, flow), "top_iou": top_overlap(saliency, flow)}


def centre_prior(height: int, width: int, sigma: float = 0.25) -> np.ndarray:
    """An isotropic Gaussian bump at the image centre, std ``sigma`` x image size; ``[H, W]``."""
    ys = (np.arange(height) + 0.5) / height - 0.5
    xs = (np.arange(width) + 0.5) / width - 0.5
    return np.exp(-(ys[:, None] ** 2 + xs[None, :] ** 2) / (2 * sigma**2))


def summarize(scores: list[dict[str, float]]) -> dict[str, float]:
    """Mean, standard error and count of each score over images."""
    out: dict[str, float] = {"n": float(len(scores))}
    for key in scores[0] if scores else []:
        vals = np.array([s[key] for s in scores])
        out[f"{key}_mean"] = float(vals.mean())
        out[f"{key}_sem"] = float(vals.std(ddof=1) / np.sqrt(len(vals))) if len(vals) > 1 else 0.0
    return out
