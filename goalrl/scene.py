"""Scene model: blocks as plain dataclasses with JSON I/O and validation. No engine imports.

Units are metres (and radians for yaw); z is up, x to the right in the camera image, y away from
the camera. A block's ``center`` is the centre of its box, ``size`` its full extents along its own
axes before yaw, and ``yaw`` a rotation about the vertical axis. Blocks have uniform density, so a
block's mass is proportional to its volume (``DENSITY`` kg/m^3).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from goalrl.core.io import atomic_write_text

SCHEMA_VERSION = 1
DENSITY = 500.0  # kg/m^3: dry wood
OVERLAP_TOLERANCE = 1e-3  # m: interpenetration allowed between touching blocks
MAX_BLOCKS = 1000  # blocks a scene file may hold (validation is quadratic in them)
GROUND_TOLERANCE = 1e-6  # m: how far a block bottom may sit below z = 0

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Block:
    """One rigid box: ``center`` (m), full ``size`` (m) along its own axes, ``yaw`` (rad)."""

    center: Vec3
    size: Vec3
    yaw: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "center"))
        object.__setattr__(self, "size", _vec3(self.size, "size"))
        object.__setattr__(self, "yaw", float(self.yaw))

    @property
    def volume(self) -> float:
        """Volume in m^3."""
        return self.size[0] * self.size[1] * self.size[2]

    @property
    def mass(self) -> float:
        """Mass in kg at the uniform ``DENSITY``."""
        return DENSITY * self.volume

    @property
    def bottom(self) -> float:
        """Height of the block's lowest face (m)."""
        return self.center[2] - self.size[2] / 2

    @property
    def top(self) -> float:
        """Height of the block's highest face (m)."""
        return self.center[2] + self.size[2] / 2

    def footprint(self) -> np.ndarray:
        """Corners of the block's horizontal footprint, shape (4, 2), counter-clockwise (m)."""
        hx, hy = self.size[0] / 2, self.size[1] / 2
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.array(self.center[:2])

    def to_dict(self) -> dict[str, Any]:
        return {"center": list(self.center), "size": list(self.size), "yaw": self.yaw}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Block:
        if not isinstance(data, dict):
            raise ValueError(f"a block must be an object with 'center' and 'size', got {data!r}")
        unknown = set(data) - {"center", "size", "yaw"}
        if unknown:
            raise ValueError(f"unknown block keys: {sorted(unknown)}")
        if "center" not in data or "size" not in data:
            raise ValueError("a block needs 'center' and 'size'")
        for name in ("center", "size"):
            value = data[name]
            if not isinstance(value, list) or not all(_is_number(v) for v in value):
                raise ValueError(f"{name} must be 3 numbers, got {_short(value)}")
        yaw = data.get("yaw", 0.0)
        if not _is_number(yaw):
            raise ValueError(f"yaw must be a number, got {_short(yaw)}")
        return cls(center=data["center"], size=data["size"], yaw=yaw)


@dataclass(frozen=True)
class Scene:
    """An ordered collection of blocks standing on the ground plane z = 0."""

    blocks: tuple[Block, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "blocks", tuple(self.blocks))

    def __len__(self) -> int:
        return len(self.blocks)

    def __iter__(self):
        return iter(self.blocks)

    @property
    def centers(self) -> np.ndarray:
        """Block centres, shape (N, 3), float64 metres."""
        return np.array([b.center for b in self.blocks], dtype=np.float64).reshape(-1, 3)

    @property
    def sizes(self) -> np.ndarray:
        """Block sizes, shape (N, 3), float64 metres."""
        return np.array([b.size for b in self.blocks], dtype=np.float64).reshape(-1, 3)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box (lo, hi) of the whole scene, each shape (3,)."""
        if not self.blocks:
            return np.zeros(3), np.zeros(3)
        pts = []
        for b in self.blocks:
            fp = b.footprint()
            for z in (b.bottom, b.top):
                pts.extend([(x, y, z) for x, y in fp])
        arr = np.array(pts)
        return arr.min(axis=0), arr.max(axis=0)

    def is_single_layer(self, tol: float = 1e-6) -> bool:
        """True when every block is axis-aligned and shares one depth plane (2D towers)."""
        if not self.blocks:
            return True
        y0 = self.blocks[0].center[1]
        return all(
            abs(b.center[1] - y0) <= tol and _axis_aligned(b.yaw) for b in self.blocks
        )

    def validate(self) -> Scene:
        """Raise ValueError naming the first offending block; return self when valid."""
        for i, b in enumerate(self.blocks):
            _check_block(i, b)
        for i in range(len(self.blocks)):
            for j in range(i + 1, len(self.blocks)):
                depth = penetration_depth(self.blocks[i], self.blocks[j])
                if depth > OVERLAP_TOLERANCE:
                    raise ValueError(
                        f"block {j} interpenetrates block {i} by {depth:.4g} m "
                        f"(tolerance {OVERLAP_TOLERANCE} m)"
                    )
        return self

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema_version": SCHEMA_VERSION,
            "blocks": [b.to_dict() for b in self.blocks],
            "meta": self.meta,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scene:
        """The scene ``data`` describes, validated (``validate``): JSON numbers only, at most
        ``MAX_BLOCKS`` blocks; ValueError naming the first offending block and its problem."""
        if not isinstance(data, dict) or not isinstance(data.get("blocks"), list):
            raise ValueError("a scene needs a 'blocks' list")
        version = data.get("schema_version", SCHEMA_VERSION)
        if version != SCHEMA_VERSION:
            raise ValueError(f"unsupported scene schema_version {version} (expected {SCHEMA_VERSION})")
        if len(data["blocks"]) > MAX_BLOCKS:
            raise ValueError(f"a scene holds at most {MAX_BLOCKS} blocks, "
                             f"got {len(data['blocks'])}")
        meta = data.get("meta", {})
        if not isinstance(meta, dict):
            raise ValueError(f"a scene's 'meta' must be an object, got {type(meta).__name__}")
        blocks = []
        for i, bd in enumerate(data["blocks"]):
            try:
                blocks.append(Block.from_dict(bd))
            except (TypeError, ValueError, OverflowError) as exc:
                raise ValueError(f"block {i}: {exc}") from exc
        return cls(blocks=tuple(blocks), meta=dict(meta)).validate()

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Scene:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"malformed scene JSON: {exc}") from exc
        except RecursionError:
            raise ValueError("malformed scene JSON: nested too deeply") from None
        return cls.from_dict(data)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write JSON atomically (temporary file + rename)."""
        atomic_write_text(Path(path), self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Scene:
        """Read and validate a scene file; ValueError ``<path>: <problem>`` on bad content."""
        p = Path(path)
        if not p.exists():
            raise FileNotFoundError(f"scene file not found: {p}")
        try:
            return cls.from_json(p.read_text())
        except (ValueError, UnicodeDecodeError) as exc:
            raise ValueError(f"{p}: {exc}") from None


def penetration_depth(a: Block, b: Block) -> float:
    """Smallest separating distance needed to part two boxes (0 when they do not overlap), m.

    Exact for boxes with vertical axes: vertical overlap combined with a 2D separating-axis
    test on the footprints.
    """
    z_overlap = min(a.top, b.top) - max(a.bottom, b.bottom)
    if z_overlap <= 0 or _circles_apart(a, b):
        return 0.0
    xy_overlap = _footprint_overlap(a.footprint(), b.footprint())
    return max(0.0, min(z_overlap, xy_overlap))


def _circles_apart(a: Block, b: Block) -> bool:
    """True when the footprints' circumscribed circles do not meet (a cheap early out)."""
    reach = (math.hypot(a.size[0], a.size[1]) + math.hypot(b.size[0], b.size[1])) / 2
    return math.hypot(a.center[0] - b.center[0], a.center[1] - b.center[1]) >= reach


def _footprint_overlap(pa: np.ndarray, pb: np.ndarray) -> float:
    """Minimum overlap along the separating axes of two convex quads (<= 0: separated)."""
    best = math.inf
    for poly in (pa, pb):
        for k in range(len(poly)):
            edge = poly[(k + 1) % len(poly)] - poly[k]
            axis = np.array([-edge[1], edge[0]])
            axis /= np.linalg.norm(axis)
            a, b = pa @ axis, pb @ axis
            best = min(best, min(a.max(), b.max()) - max(a.min(), b.min()))
    return float(best)


def _check_block(i: int, b: Block) -> None:
    if not all(math.isfinite(v) for v in (*b.center, *b.size, b.yaw)):
        raise ValueError(f"block {i}: center, size and yaw must be finite numbers")
    if min(b.size) <= 0:
        raise ValueError(f"block {i}: size must be positive, got {b.size}")
    if b.bottom < -GROUND_TOLERANCE:
        raise ValueError(f"block {i}: below the ground (bottom at z = {b.bottom:.4g} m)")


def _is_number(value: object) -> bool:
    """A JSON number: int or float, not bool (``float('1')`` and ``True`` are not numbers)."""
    return isinstance(value, int | float) and not isinstance(value, bool)


def _short(value: object, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters for an error message."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _axis_aligned(yaw: float, tol: float = 1e-9) -> bool:
    r = math.remainder(yaw, math.pi / 2)
    return abs(r) <= tol


def _vec3(value: Iterable[float] | Sequence[float], name: str) -> Vec3:
    if isinstance(value, str | bytes):
        raise ValueError(f"{name} must be 3 numbers, got {_short(value)}")
    try:
        vals = tuple(float(v) for v in value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be 3 numbers, got {_short(value)}") from exc
    if len(vals) != 3:
        raise ValueError(f"{name} must be 3 numbers, got {len(vals)}")
    return (vals[0], vals[1], vals[2])
