"""Another view of a finished dataset: the same scenes and labels, drawn from another camera (ours).

Physics labels a tower once; ``render_view`` draws every scene of a dataset again from a ``View``
into a new dataset folder, with no simulation. A view is a camera centred on each tower like the
fixed camera (aimed at the centre of the scene's box, its clip planes and ground), with its own

- ``elevation_deg``: the camera's elevation above the horizontal (the fixed camera: 12 degrees);
- ``azimuth_deg``: where it stands around the tower, counter-clockwise seen from above: 0 the
  front (on -y, looking along +y, image right = +x), 90 the side (on +x, looking along -x, across
  the blocks' long side: image right = +y), 180 the back, 270 the other side;
- its scale, one of
  - ``window_m``: the height and width (m) of the square it sees in the plane through the tower's
    centre, square to the view axis, at the fixed camera's distance (``render.FIXED_DISTANCE``)
    (``None``: the fixed camera's field of view, about 38 m). One window for every scene keeps one
    image scale for every group: ``pixels_per_metre`` = image side / window;
  - ``own_scale``: each source row's own ``pixels_per_metre`` (rescaled to the view's image size),
    at the generator's field of view (``render.FOV_DEG``) and the distance that gives that scale:
    the source camera's own distance, so a view of a group-camera dataset has its group's scale
    and perspective, and ``View(azimuth_deg=90, own_scale=True)`` is the dataset's own camera
    turned 90 degrees about the vertical through the tower's centre (the side view: same scale,
    same elevation, so an image row is the same height in both views). The source rows must
    hold ``pixels_per_metre`` (fixed- and group-camera datasets, and views, do; fit-camera ones
    do not).

The new folder holds ``images/``, ``masks/`` and the index (each row as in the source, with the
view's ``pixels_per_metre`` and ``in_view``: whether the tower's mask stays off the image border);
``metadata.json`` is the source's plus a ``view`` entry, ``summary.json`` the source's. The
metadata is written first and the index last, so a killed run resumes when rerun (one run at a
time per folder: it holds the folder's lock). There are no after frames (the source does not record final poses), so CAM-vs-flow cannot run on a view.

    goalrl data view SRC --out DST [--elevation DEG] [--azimuth DEG] [--window M | --own-scale]
        [--image-size PX] [--workers N]

A view at the defaults of the two new settings (``azimuth_deg`` 0, ``own_scale`` False) has the
name, ``metadata.json`` and bytes it had before they existed.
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
NAME_PATTERN = re.compile(r"e(?P<elevation>\d+(?:\.\d+)?)-(?:full|(?P<own>own)|w(?P<window>\d+(?:\.\d+)?)m)"
                          r"(?:-a(?P<azimuth>\d+(?:\.\d+)?))?")
SIDE_AZIMUTH = 90.0  # deg: the side view (on +x, looking along -x)
# the settings a view entry leaves out at these values: views made before they existed keep their
# metadata.json bytes (and a finished one is found finished)
NEW_DEFAULTS = {"azimuth_deg": 0.0, "own_scale": False}


@dataclass(frozen=True)
class View:
    """A camera ``elevation_deg`` above the horizontal at ``azimuth_deg`` around the tower (0 the
    front, 90 the side), seeing ``window_m`` x ``window_m`` metres at the tower's centre (None: the
    fixed camera's field of view) or, ``own_scale``, at each source row's own scale."""

    elevation_deg: float = render.ELEVATION_DEG
    window_m: float | None = None
    azimuth_deg: float = 0.0
    own_scale: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.elevation_deg < 90.0:
            raise ValueError(f"elevation must be in [0, 90) degrees, got {self.elevation_deg!r}")
        if self.window_m is not None and not self.window_m > 0:
            raise ValueError(f"window must be a positive number of metres, got {self.window_m!r}")
        if not 0.0 <= self.azimuth_deg < 360.0:
            raise ValueError(f"azimuth must be in [0, 360) degrees (0 the front, 90 the side), "
                             f"got {self.azimuth_deg!r}")
        if self.own_scale and self.window_m is not None:
            raise ValueError("a view has one scale: a window (--window) or the source rows' own "
                             "(--own-scale), not both")

    @classmethod
    def from_name(cls, name: str) -> View:
        """The view a ``name`` stands for (``e30-w16m``, ``e12-full``, ``e12-own-a90``);
        ValueError otherwise."""
        match = NAME_PATTERN.fullmatch(name)
        if match is None:
            raise ValueError(f"a view name is e<elevation deg>-full or e<elevation deg>-w<window m>m "
                             f"or e<elevation deg>-own, then -a<azimuth deg> for a camera off the "
                             f"front (e.g. e30-w16m, e12-own-a90), got {name!r}")
        window = None if match["window"] is None else float(match["window"])
        azimuth = 0.0 if match["azimuth"] is None else float(match["azimuth"])
        return cls(elevation_deg=float(match["elevation"]), window_m=window, azimuth_deg=azimuth,
                   own_scale=match["own"] is not None)

    @classmethod
    def side(cls) -> View:
        """The side view at the dataset's own scale and elevation (``e12-own-a90``)."""
        return cls(azimuth_deg=SIDE_AZIMUTH, own_scale=True)

    @property
    def fov_deg(self) -> float:
        """The vertical (and horizontal) field of view, degrees."""
        if self.window_m is None:
            return render.FOV_DEG
        return math.degrees(2 * math.atan(self.window_m / 2 / render.FIXED_DISTANCE))

    @property
    def name(self) -> str:
        """A folder-safe name, e.g. ``e30-w16m`` (``e12-full``: the fixed camera's field of view;
        ``e12-own-a90``: the side view at each row's own scale)."""
        window = "own" if self.own_scale else "full" if self.window_m is None else f"w{self.window_m:g}m"
        azimuth = "" if self.azimuth_deg == 0 else f"-a{self.azimuth_deg:g}"
        return f"e{self.elevation_deg:g}-{window}{azimuth}"

    def direction(self) -> np.ndarray:
        """Unit vector from the camera's target to its eye (the front: ``render.front_direction``)."""
        e = math.radians(self.elevation_deg)
        if self.azimuth_deg == 0:  # the front, as it always was computed
            return np.array([0.0, -math.cos(e), math.sin(e)])
        across, along = _turn(self.azimuth_deg)
        return np.array([across * math.cos(e), -along * math.cos(e), math.sin(e)])

    def camera(self, scene: Scene, size: int, distance: float | None = None) -> CameraSpec:
        """The camera for ``scene`` at ``size`` x ``size`` px, ``distance`` m from the box centre
        (None: ``render.FIXED_DISTANCE``; an ``own_scale`` view gives each row's, ``_distance``)."""
        return render.camera_at(scene, size, render.FIXED_DISTANCE if distance is None else distance,
                                self.direction(), self.fov_deg)


def _turn(azimuth_deg: float) -> tuple[float, float]:
    """``(sin, cos)`` of the azimuth, exact at multiples of 90 degrees (the side view's eye lies
    on the x axis through the target, not 4e-15 m off it)."""
    exact = {0.0: (0.0, 1.0), 90.0: (1.0, 0.0), 180.0: (0.0, -1.0), 270.0: (-1.0, 0.0)}
    if azimuth_deg in exact:
        return exact[azimuth_deg]
    a = math.radians(azimuth_deg)
    return math.sin(a), math.cos(a)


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
    source_meta = layout.read_metadata(src)
    scale = _Scale(view, image_size, _own_scales(src, source_meta, rows) if view.own_scale else None)
    meta = {**source_meta, VIEW_KEY: _view_entry(src, view, image_size)}
    busy = (f"{dst} is being written by another `goalrl data view` (it holds the folder's lock); "
            "wait for it to finish, then rerun to resume")
    with folder_lock(dst, busy):
        if _finished(dst, meta):
            return len(layout.read_index(dst))
        kept = _prepare(dst, meta, rows, scale)  # metadata.json first: a rerun resumes
        todo = [row for row in rows if row["id"] not in kept]
        chunks = [todo[i:i + CHUNK] for i in range(0, len(todo), CHUNK)]
        for done in _progress(_draw_all(dst, scale, chunks, workers), len(chunks), progress):
            kept.update((row["id"], row) for row in done)
        out = [kept[row["id"]] for row in rows]  # the source's order
        shutil.copy(src / layout.SUMMARY_NAME, dst / layout.SUMMARY_NAME)
        layout.write_index(dst, out)  # last: the view is finished
    return len(out)


def view_of(root: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The ``view`` entry of a dataset's metadata.json (None: the dataset as generated)."""
    entry: dict[str, Any] | None = layout.read_metadata(Path(root)).get(VIEW_KEY)
    return entry


@dataclass(frozen=True)
class _Scale:
    """A view at one image size and, ``own_scale``, each source row's camera distance (m) by id."""

    view: View
    size: int
    distances: dict[str, float] | None = None

    def distance(self, row: dict[str, Any]) -> float | None:
        """The row's camera distance (None: the view's, ``render.FIXED_DISTANCE``)."""
        return None if self.distances is None else self.distances[str(row["id"])]

    def pixels_per_metre(self, row: dict[str, Any]) -> float:
        """The row's image scale at the view's size (the one of every row but for own scales)."""
        distance = self.distance(row)
        if distance is None:
            return round(_scale(self.view, self.size), 6)
        return round(self.size / 2 / math.tan(math.radians(self.view.fov_deg) / 2) / distance, 6)


def _own_scales(src: Path, meta: dict[str, Any], rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """By scene id, the distance (m) at which the generator's field of view gives the row's own
    ``pixels_per_metre`` (recorded at the source's image size): the source camera's distance."""
    size = source_image_size(meta)
    focal = size / 2 / math.tan(math.radians(render.FOV_DEG) / 2)
    out = {}
    for row in rows:
        ppm = row.get("pixels_per_metre")
        if isinstance(ppm, bool) or not isinstance(ppm, int | float) or not ppm > 0:
            raise ValueError(f"{src}: --own-scale needs each row's pixels_per_metre, and scene "
                             f"{row['id']} has none (a dataset of the fit camera, or made before "
                             "scales were recorded)")
        out[str(row["id"])] = focal / float(ppm)
    return out


def source_image_size(meta: dict[str, Any]) -> int:
    """The side (px) of a dataset's images, at which its rows' ``pixels_per_metre`` hold: its
    view's, for a view, else its generator config's."""
    entry = meta.get(VIEW_KEY)
    return int(entry["image_size"] if entry is not None else meta["config"]["image_size"])


def _view_entry(src: Path, view: View, image_size: int) -> dict[str, Any]:
    settings = {k: v for k, v in asdict(view).items()
                if k not in NEW_DEFAULTS or v != NEW_DEFAULTS[k]}
    return {**settings, "fov_deg": round(view.fov_deg, 6), "image_size": image_size,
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
    dst: Path, meta: dict[str, Any], rows: Sequence[dict[str, Any]], scale: _Scale,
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
            kept[row["id"]] = _row(row, scale, mask)
    return kept


def _decoded(path: Path) -> np.ndarray | None:
    """The PNG at ``path`` as an array; None when it is missing or does not decode."""
    from PIL import Image

    try:
        with Image.open(path) as image:
            return np.asarray(image)
    except (OSError, SyntaxError, ValueError):
        return None


def _row(row: dict[str, Any], scale: _Scale, mask: np.ndarray) -> dict[str, Any]:
    """The view's index row of a scene: the source's plus its scale and whether it stays in view."""
    return {**row, "pixels_per_metre": scale.pixels_per_metre(row),
            "in_view": not _touches_border(mask)}


def _draw_all(
    dst: Path, scale: _Scale, chunks: Sequence[list[dict[str, Any]]], workers: int
) -> Iterator[list[dict[str, Any]]]:
    if workers <= 1:
        yield from (_draw_chunk(dst, scale, chunk) for chunk in chunks)
        return
    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(workers, ctx, initializer=exit_with_parent,
                             initargs=(os.getpid(),)) as pool:
        yield from pool.map(_draw_chunk, *zip(*[(dst, _cut(scale, c), c) for c in chunks],
                                              strict=True))


def _cut(scale: _Scale, rows: Sequence[dict[str, Any]]) -> _Scale:
    """``scale`` with the distances of ``rows`` only (what a worker's chunk needs)."""
    if scale.distances is None:
        return scale
    return _Scale(scale.view, scale.size, {str(r["id"]): scale.distances[str(r["id"])] for r in rows})


_CLIENT: dict[str, Any] = {}  # per-process renderer client


def _draw_chunk(dst: Path, scale: _Scale, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    if "client" not in _CLIENT:
        _CLIENT["client"] = TinyRendererClient(render.wood_texture())
    client = _CLIENT["client"]
    out = []
    for row in rows:
        scene = Scene.from_dict({"blocks": row["blocks"]})
        frame = client.draw(scene, scale.view.camera(scene, scale.size, scale.distance(row)))
        atomic_write_bytes(layout.png_path(dst, layout.IMAGES, row["id"]), render.encode_png(frame.rgb))
        atomic_write_bytes(layout.png_path(dst, layout.MASKS, row["id"]), render.encode_png(frame.mask))
        out.append(_row(row, scale, frame.mask))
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
