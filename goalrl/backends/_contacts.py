"""Geometry for the analytic backend: axis-aligned boxes and their face contacts.

All arrays are float64 metres. A contact joins body ``a`` (on the negative side along ``axis``) to
body ``b`` (on the positive side); ``a = -1`` is the ground. Its region is the rectangle where the
two faces overlap (degenerate along ``axis``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from goalrl.scene import Scene

GROUND = -1  # body index of the ground in contacts
AXIS_TOL = 1e-6  # rad: how far a yaw may be from a multiple of 90 degrees


@dataclass(frozen=True)
class Boxes:
    """Axis-aligned boxes: ``lo`` / ``hi`` corners (N, 3) m, ``mass`` (N,) kg."""

    lo: np.ndarray
    hi: np.ndarray
    mass: np.ndarray

    @property
    def com(self) -> np.ndarray:
        """Centres of mass (N, 3), m (uniform density: the box centres)."""
        return 0.5 * (self.lo + self.hi)


@dataclass(frozen=True)
class Contact:
    """Face contact between ``a`` (below / left) and ``b`` (above / right) along ``axis``."""

    a: int
    b: int
    axis: int
    lo: np.ndarray  # (3,) region corner, m
    hi: np.ndarray  # (3,) region corner, m


def boxes_of(scene: Scene) -> Boxes:
    """Axis-aligned extents of every block; ValueError when a yaw is not a multiple of 90 deg."""
    sizes = scene.sizes.copy()
    for i, b in enumerate(scene.blocks):
        quarter = b.yaw / (math.pi / 2)
        if abs(quarter - round(quarter)) * (math.pi / 2) > AXIS_TOL:
            raise ValueError(
                f"the grid backend needs axis-aligned blocks (yaw a multiple of 90 degrees); "
                f"block {i} has yaw {b.yaw:.4g} rad"
            )
        if round(quarter) % 2:
            sizes[i, [0, 1]] = sizes[i, [1, 0]]
    half = sizes / 2
    mass = np.array([b.mass for b in scene.blocks], dtype=np.float64)
    return Boxes(scene.centers - half, scene.centers + half, mass)


def find_contacts(boxes: Boxes, tol: float) -> list[Contact]:
    """Every face contact with positive area: touching faces (gap within ``tol``) that overlap by
    more than ``tol`` in both other directions. Ground contacts first, then pairs in index order."""
    lo, hi = boxes.lo, boxes.hi
    out = [
        Contact(GROUND, int(i), 2, _with(lo[i], 2, 0.0), _with(hi[i], 2, 0.0))
        for i in np.flatnonzero(np.abs(lo[:, 2]) <= tol)
    ]
    gap = lo[None, :, :] - hi[:, None, :]  # gap[i, j, k]: j's low face minus i's high face
    over = np.minimum(hi[:, None, :], hi[None, :, :]) - np.maximum(lo[:, None, :], lo[None, :, :])
    for k in range(3):
        others = [m for m in range(3) if m != k]
        touch = (np.abs(gap[:, :, k]) <= tol) & (over[:, :, others] > tol).all(axis=2)
        np.fill_diagonal(touch, False)
        for i, j in zip(*np.nonzero(touch), strict=True):
            rlo = np.maximum(lo[i], lo[j])
            rhi = np.minimum(hi[i], hi[j])
            plane = 0.5 * (hi[i, k] + lo[j, k])
            out.append(Contact(int(i), int(j), k, _with(rlo, k, plane), _with(rhi, k, plane)))
    return out


def _with(v: np.ndarray, k: int, value: float) -> np.ndarray:
    out = np.array(v, dtype=np.float64)
    out[k] = value
    return out
