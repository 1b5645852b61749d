"""The one module that knows a tower dataset on disk: names, index, splits, image files, provenance.

Layout (DESIGN.md, "Dataset on disk"; docs/dataset.md has the full schema)::

    DIR/metadata.json          schema version, generator config, seed, label definition, version
    DIR/images/<id>.png        RGB before simulation
    DIR/masks/<id>.png         foreground mask (255 on blocks)
    DIR/after/<id>.png         frame after simulation, same camera
    DIR/images/metadata.jsonl  the index: one row per scene (``file_name``, ``id``, ``group``,
                               ``split``, ``stable``, ...), loadable by Hugging Face ``imagefolder``
    DIR/records/<id>.json      the row of each finished scene (what resuming reads)
    DIR/summary.json           per group: scenes, stable count, natural stable rate, attempts

Readers go through ``read_index`` (validated rows), ``select_rows`` (the split selection),
``image_path`` / ``after_path`` and ``load_image`` (the one image preprocessing: training, eval,
prediction, CAM/flow, the study and placement see the same pixels). The writer goes through
``prepare_folder``, ``png_path``, ``record_path`` and ``write_index``.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from goalrl.core.io import atomic_write_text

if TYPE_CHECKING:  # readers (the study's help path included) need no generator modules
    from goalrl.towers.jobs import GenerateConfig

SCHEMA_VERSION = 1
METADATA_NAME = "metadata.json"
SUMMARY_NAME = "summary.json"
IMAGES, MASKS, AFTER, RECORDS = "images", "masks", "after", "records"
IMAGE_FOLDERS = (IMAGES, MASKS, AFTER)  # one <id>.png per scene in each
SUBFOLDERS = (*IMAGE_FOLDERS, RECORDS)
INDEX_NAME = f"{IMAGES}/metadata.jsonl"
SPLITS = ("train", "test")
ROW_KEYS = ("file_name", "id", "group", "split", "stable")  # what every reader relies on
ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,127}$")  # a scene id is a safe file stem



# --- files -----------------------------------------------------------------------------------


def index_path(root: str | Path) -> Path:
    """``DIR/images/metadata.jsonl``."""
    return Path(root) / INDEX_NAME


def png_path(root: str | Path, folder: str, scene_id: str) -> Path:
    """``DIR/<folder>/<id>.png`` for ``folder`` in ``IMAGE_FOLDERS``."""
    return Path(root) / folder / f"{scene_id}.png"


def record_path(root: str | Path, scene_id: str) -> Path:
    """``DIR/records/<id>.json``: the row of a finished scene."""
    return Path(root) / RECORDS / f"{scene_id}.json"


def image_path(root: str | Path, row: dict[str, Any], mask: bool = False) -> Path:
    """A row's RGB image (``images/<file_name>``) or, ``mask=True``, its mask (``masks/<id>.png``)."""
    if mask:
        return png_path(root, MASKS, str(row["id"]))
    return Path(root) / IMAGES / str(row["file_name"])


def after_path(root: str | Path, row: dict[str, Any]) -> Path:
    """A row's frame after simulation (``after/<id>.png``)."""
    return png_path(root, AFTER, str(row["id"]))


# --- the index -------------------------------------------------------------------------------


def read_index(root: str | Path) -> list[dict[str, Any]]:
    """The rows of ``DIR/images/metadata.jsonl``, in file order (blank lines skipped).

    FileNotFoundError naming a missing index; ValueError naming the file and the 1-based line of
    a row that is not JSON, lacks one of ``ROW_KEYS``, has an unsafe id, or a ``file_name``
    outside ``images/``.
    """
    index = index_path(root)
    if not index.is_file():
        raise FileNotFoundError(_missing(root, index))
    with index.open() as fh:
        return [_parse_row(line, f"{index}:{n}") for n, line in enumerate(fh, start=1) if line.strip()]


def _missing(root: str | Path, path: Path) -> str:
    return f"no dataset at {root}: {path} is missing (this folder is not a goalrl dataset)"


def _parse_row(line: str, where: str) -> dict[str, Any]:
    try:
        row = json.loads(line)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where}: not valid JSON ({exc.msg})") from None
    if not isinstance(row, dict) or any(k not in row for k in ROW_KEYS):
        raise ValueError(f"{where}: a row needs the keys {', '.join(ROW_KEYS)}")
    if not ID_PATTERN.fullmatch(str(row["id"])):
        raise ValueError(f"{where}: bad image id {str(row['id'])!r}")
    if Path(str(row["file_name"])).name != row["file_name"] or row["file_name"] in ("", ".", ".."):
        raise ValueError(f"{where}: file_name {row['file_name']!r} is outside {IMAGES}/")
    return row


def write_index(root: str | Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write ``DIR/images/metadata.jsonl`` atomically: one canonical JSON row per line."""
    atomic_write_text(index_path(root), "".join(dumps(r) + "\n" for r in rows))


def select_rows(
    rows: list[dict[str, Any]], split: str, groups: Sequence[str] | None = None
) -> list[dict[str, Any]]:
    """Rows of ``split`` ("train" | "test") whose group is in ``groups`` (None = all), in order.

    ValueError for another split or a group the rows do not hold.
    """
    if split not in SPLITS:
        raise ValueError(f"split must be 'train' or 'test', got {split!r}")
    present = set(row["group"] for row in rows)
    if groups is not None:
        missing = [g for g in groups if g not in present]
        if missing:
            raise ValueError(f"groups not in dataset: {missing}; present: {sorted(present)}")
    wanted = set(groups) if groups is not None else present
    return [r for r in rows if r["split"] == split and r["group"] in wanted]


# --- images ----------------------------------------------------------------------------------


def load_image(path: str | Path, size: int | None, mask: bool) -> np.ndarray:
    """One PNG as uint8 ``[C, H, W]`` (C = 1 for a mask, as one grey channel, else 3 RGB).

    ``size``: resized to ``size`` x ``size`` with PIL's (antialiased) bilinear filter, masks too
    (what every published result was trained and evaluated with); None keeps the file's size.
    FileNotFoundError for a missing file, ValueError naming a truncated or undecodable one.
    """
    from PIL import Image

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"image not found: {path}")
    try:
        with Image.open(path) as raw:
            img = raw.convert("L" if mask else "RGB")
    except OSError as exc:  # truncated or not an image (PIL's UnidentifiedImageError too)
        raise ValueError(f"{path}: not a readable image ({exc})") from None
    if size is not None and img.size != (size, size):
        img = img.resize((size, size), Image.Resampling.BILINEAR)
    arr = np.array(img, dtype=np.uint8)
    return arr[None] if mask else arr.transpose(2, 0, 1).copy()


# --- provenance: metadata.json, records, summary, digest ------------------------------------


def dumps(obj: Any) -> str:
    """Canonical one-line JSON (sorted keys): the same object always gives the same bytes."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def read_metadata(root: str | Path) -> dict[str, Any]:
    """``DIR/metadata.json`` as a dict; FileNotFoundError naming a missing file."""
    path = Path(root) / METADATA_NAME
    if not path.is_file():
        raise FileNotFoundError(_missing(root, path))
    result: dict[str, Any] = json.loads(path.read_text())
    return result


def read_record(root: str | Path, scene_id: str) -> dict[str, Any]:
    """The row of a finished scene, from ``DIR/records/<id>.json``."""
    result: dict[str, Any] = json.loads(record_path(root, scene_id).read_text())
    return result


def config_from(meta: dict[str, Any]) -> GenerateConfig:
    """The GenerateConfig recorded in a metadata.json dict; a key it lacks has its ``jobs.LEGACY``
    value (a dataset made before that choice existed: column towers, the fit camera, full runs)."""
    from goalrl.towers.jobs import LEGACY, GenerateConfig

    fields = {**LEGACY, **meta["config"]}
    fields["groups"] = tuple(fields["groups"])
    return GenerateConfig(**fields)


def is_temporary(path: Path) -> bool:
    """Names made by goalrl.scene.atomic_write_*: ``.<name>.<random>.tmp``."""
    return path.name.startswith(".") and path.name.endswith(".tmp")


def remove_temporaries(root: Path) -> int:
    """Delete temporaries left in ``root`` and its subfolders by a killed run; return how many."""
    count = 0
    for folder in [root, *(root / s for s in SUBFOLDERS)]:
        if folder.is_dir():
            for p in folder.iterdir():
                if is_temporary(p) and p.is_file():
                    p.unlink()
                    count += 1
    return count


def dataset_digest(root: str | Path) -> str:
    """SHA-256 over every file's relative path and bytes (sorted): equal digests, equal datasets."""
    root = Path(root)
    h = hashlib.sha256()
    for p in sorted(q for q in root.rglob("*") if q.is_file()):
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()
