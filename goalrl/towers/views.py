"""Another view of a finished dataset: the same scenes and labels, drawn from another camera (ours).

Physics labels a tower once; ``render_view`` draws every scene of a dataset again from a ``View``
into a new dataset folder, with no simulation. A view is a front camera at the fixed camera's
distance (``render.FIXED_DISTANCE``), centred on each tower like it, with its own

- ``elevation_deg``: the camera's elevation above the horizontal (the fixed camera: 12 degrees);
- ``window_m``: the height and width (m) of the square it sees in the plane through the tower's
  centre, square to the view axis (``None``: the fixed camera's field of view, about 38 m). One
  window for every scene keeps one image scale for every group: ``pixels_per_metre`` = image
  side / window.

The new folder holds ``images/``, ``masks/`` and the index (each row as in the source, with the
view's ``pixels_per_metre`` and ``in_view``: whether the tower's mask stays off the image border);
``metadata.json`` is the source's plus a ``view`` entry, ``summary.json`` the source's. The
metadata is written first and the index last, so a killed run resumes when rerun (one run at a
time per folder: it holds the folder's lock). There are no after frames (the source does not record final poses), so CAM-vs-flow cannot run on a view.

    goalrl data view SRC --out DST [--elevation DEG] [--window M] [--image-size PX] [--workers N]
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing as mp
import os
import re
import shutil
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from goalrl.backends.pybullet_render import CameraSpec, TinyRendererClient
from goalrl.core.folders import folder_lock
from goalrl.core.io import atomic_write_bytes, atomic_write_text
from goalrl.core.parallel import exit_with_parent
from goalrl.scene import Scene
from goalrl.towers import layout, render

VIEW_KEY = "view"  # metadata.json entry of a view dataset
MAX_WORKERS = 4096  # as goalrl data generate
CHUNK = 64  # scenes per worker task
NAME_PATTERN = re.compile(r"e(?P<elevation>\d+(?:\.\d+)?)-(?:full|w(?P<window>\d+(?:\.\d+)?)m)")


@dataclass(frozen=True)
class View:
    """A front camera: ``elevation_deg`` above the horizontal, seeing ``window_m`` x ``window_m``
    metres at the tower's centre (None: the fixed camera's field of view)."""

    elevation_deg: float = render.ELEVATION_DEG
    window_m: float | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.elevation_deg < 90.0:
            raise ValueError(f"elevation must be in [0, 90) degrees, got {self.elevation_deg!r}")
        if self.window_m is not None and not self.window_m > 0:
            raise ValueError(f"window must be a positive number of metres, got {self.window_m!r}")

    @classmethod
    def from_name(cls, name: str) -> View:
        """The view a ``name`` stands for (``e30-w16m``, ``e12-full``); ValueError otherwise."""
        match = NAME_PATTERN.fullmatch(name)
        if match is None:
            raise ValueError(f"a view name is e<elevation deg>-full or e<elevation deg>-w<window m>m "
                             f"(e.g. e30-w16m), got {name!r}")
        window = None if match["window"] is None else float(match["window"])
        return cls(elevation_deg=float(match["elevation"]), window_m=window)

    @property
    def fov_deg(self) -> float:
        """The vertical (and horizontal) field of view, degrees."""
        if self.window_m is None:
            return render.FOV_DEG
        return math.degrees(2 * math.atan(self.window_m / 2 / render.FIXED_DISTANCE))

    @property
    def name(self) -> str:
        """A folder-safe name, e.g. ``e30-w16m`` (``e12-full``: the fixed camera's field of view)."""
        window = "full" if self.window_m is None else f"w{self.window_m:g}m"
        return f"e{self.elevation_deg:g}-{window}"

    def camera(self, scene: Scene, size: int) -> CameraSpec:
        """The camera for ``scene`` at ``size`` x ``size`` px (a ``render.CameraRule``)."""
        lo, hi = scene.bounds()
        target = (lo + hi) / 2
        e = math.radians(self.elevation_deg)
        eye = target + render.FIXED_DISTANCE * np.array([0.0, -math.cos(e), math.sin(e)])
        return CameraSpec(tuple(eye.tolist()), tuple(target.tolist()), self.fov_deg, size,
                                 size, render.FIXED_NEAR, render.FIXED_FAR, backdrop=True)


def render_view(
    src: str | os.PathLike[str], dst: str | os.PathLike[str], view: View, image_size: int,
    workers: int = 1, progress: bool = True,
) -> int:
    """Draw every scene of dataset ``src`` from ``view`` at ``image_size`` px into ``dst``.

    ``dst`` must be new or empty, or a view of the same source, view and size: a finished one
    (nothing is drawn: its scene count is returned) or one a killed run left (it resumes: the
    scenes whose image and mask decode are kept, the others drawn). Same inputs, same bytes, for
    any ``workers``, resumed or not. One run at a time per ``dst`` (it holds the folder's lock).
    """
    src, dst = Path(src), Path(dst)
    render.check_image_size(image_size)
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise ValueError(f"--workers must be an integer from 1 to {MAX_WORKERS}, got {workers!r}")
    rows = layout.read_index(src)
    meta = {**layout.read_metadata(src), VIEW_KEY: _view_entry(src, view, image_size)}
    busy = (f"{dst} is being written by another `goalrl data view` (it holds the folder's lock); "
            "wait for it to finish, then rerun to resume")
    with folder_lock(dst, busy):
        if _finished(dst, meta):
            return len(layout.read_index(dst))
        kept = _prepare(dst, meta, rows, view, image_size)  # metadata.json first: a rerun resumes
        todo = [row for row in rows if row["id"] not in kept]
        chunks = [todo[i:i + CHUNK] for i in range(0, len(todo), CHUNK)]
        for done in _progress(_draw_all(dst, view, image_size, chunks, workers), len(chunks), progress):
            kept.update((row["id"], row) for row in done)
        out = [kept[row["id"]] for row in rows]  # the source's order
        shutil.copy(src / layout.SUMMARY_NAME, dst / layout.SUMMARY_NAME)
        layout.write_index(dst, out)  # last: the view is finished
    return len(out)


def view_of(root: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The ``view`` entry of a dataset's metadata.json (None: the dataset as generated)."""
    entry: dict[str, Any] | None = layout.read_metadata(Path(root)).get(VIEW_KEY)
    return entry


def _view_entry(src: Path, view: View, image_size: int) -> dict[str, Any]:
    return {**asdict(view), "fov_deg": round(view.fov_deg, 6), "image_size": image_size,
            "distance_m": render.FIXED_DISTANCE, "source": str(src),
            "source_index_sha256": hashlib.sha256(layout.index_path(src).read_bytes()).hexdigest()}


def _finished(dst: Path, meta: dict[str, Any]) -> bool:
    path = dst / layout.METADATA_NAME
    if not path.is_file():
        return False
    if json.loads(path.read_text()) != json.loads(json.dumps(meta)):
        raise ValueError(f"{dst} holds another view or dataset; choose a new --out")
    return layout.index_path(dst).is_file()


def _prepare(
    dst: Path, meta: dict[str, Any], rows: Sequence[dict[str, Any]], view: View, size: int,
) -> dict[str, dict[str, Any]]:
    """Make ``dst`` a view in progress (``metadata.json`` written first); the index rows of the
    scenes a killed run of the same view finished (both PNGs decode), by id.

    A folder without metadata.json must be empty but for ``images/`` and ``masks/`` (a view
    half-written by an older goalrl, which wrote the metadata last: drawn again in full).
    """
    if (dst / layout.METADATA_NAME).is_file():  # _finished checked it is this very view
        found = dst
    elif any(p.name not in (layout.IMAGES, layout.MASKS) for p in dst.iterdir()):
        raise ValueError(f"{dst} exists and is not an empty folder")
    else:
        found = None
    layout.remove_temporaries(dst)
    for folder in (layout.IMAGES, layout.MASKS):
        (dst / folder).mkdir(parents=True, exist_ok=True)
    atomic_write_text(dst / layout.METADATA_NAME, json.dumps(meta, indent=1, sort_keys=True) + "\n")
    if found is None:
        return {}
    kept: dict[str, dict[str, Any]] = {}
    for row in rows:
        mask = _decoded(layout.png_path(dst, layout.MASKS, row["id"]))
        if mask is not None and _decoded(layout.png_path(dst, layout.IMAGES, row["id"])) is not None:
            kept[row["id"]] = _row(row, view, size, mask)
    return kept


def _decoded(path: Path) -> np.ndarray | None:
    """The PNG at ``path`` as an array; None when it is missing or does not decode."""
    from PIL import Image

    try:
        with Image.open(path) as image:
            return np.asarray(image)
    except (OSError, SyntaxError, ValueError):
        return None


def _row(row: dict[str, Any], view: View, size: int, mask: np.ndarray) -> dict[str, Any]:
    """The view's index row of a scene: the source's plus its scale and whether it stays in view."""
    return {**row, "pixels_per_metre": round(_scale(view, size), 6),
            "in_view": not _touches_border(mask)}


def _draw_all(
    dst: Path, view: View, size: int, chunks: Sequence[list[dict[str, Any]]], workers: int
) -> Iterator[list[dict[str, Any]]]:
    if workers <= 1:
        yield from (_draw_chunk(dst, view, size, chunk) for chunk in chunks)
        return
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(workers, ctx, initializer=exit_with_parent,
                             initargs=(os.getpid(),)) as pool:
        yield from pool.map(_draw_chunk, *zip(*[(dst, view, size, c) for c in chunks], strict=True))


_CLIENT: dict[str, Any] = {}  # per-process renderer client


def _draw_chunk(dst: Path, view: View, size: int, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    if "client" not in _CLIENT:
        _CLIENT["client"] = TinyRendererClient(render.wood_texture())
    client = _CLIENT["client"]
    out = []
    for row in rows:
        scene = Scene.from_dict({"blocks": row["blocks"]})
        frame = client.draw(scene, view.camera(scene, size))
        atomic_write_bytes(layout.png_path(dst, layout.IMAGES, row["id"]), render.encode_png(frame.rgb))
        atomic_write_bytes(layout.png_path(dst, layout.MASKS, row["id"]), render.encode_png(frame.mask))
        out.append(_row(row, view, size, frame.mask))
    return out


def _scale(view: View, size: int) -> float:
    half = math.tan(math.radians(view.fov_deg) / 2) * render.FIXED_DISTANCE
    return size / (2 * half)


def _touches_border(mask: np.ndarray) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def _progress(items: Iterator[Any], total: int, show: bool) -> Iterator[Any]:
    if not show:
        return items
    from tqdm import tqdm

    return iter(tqdm(items, total=total, desc="view", unit="chunk"))
