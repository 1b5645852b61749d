"""Human rating study: the test-split catalog, each subject's balanced sample, the SQLite store.

The paper shows each subject 96 test images, 6 from each of the 16 scene groups, and asks for a
rating from 1 (definitely unstable) to 5 (definitely stable) with no time limit. Here a subject's
sample is ``per_group`` images (default 6) from every group present in the dataset's test split, so
a dataset with fewer groups gives a proportionally smaller sample (6 x groups present); a group with
fewer test images than ``per_group`` contributes all it has. The sample is drawn by a generator
seeded from the study seed and the subject id (same id, same images, same order), stored in the
database on the subject's first visit, and never redrawn: a subject who comes back resumes.

The HTTP app is in ``study_app.py``, the report in ``study_report.py``, the CLI in ``study_cli.py``.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from goalrl.study.store import RatingStore, StudyInputError
from goalrl.towers.layout import ID_PATTERN, image_path, index_path, read_index, select_rows

PER_GROUP = 6
CHOICES: dict[int, str] = {
    1: "Definitely unstable",
    2: "Probably unstable",
    3: "Cannot tell",
    4: "Probably stable",
    5: "Definitely stable",
}
SUBJECT_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.@-]{0,63}$")

__all__ = ["CHOICES", "PER_GROUP", "Catalog", "StudyImage", "Study", "StudyInputError",
           "subject_sample", "check_subject"]


@dataclass(frozen=True)
class StudyImage:
    """One test-split image: id, scene group, simulated label, RGB file and foreground-mask file."""

    id: str
    group: str
    stable: bool
    path: Path
    mask_path: Path


class Catalog:
    """The test split of a dataset folder (``goalrl.towers.layout.read_index``), keyed by image id."""

    def __init__(self, root: Path, images: dict[str, StudyImage]) -> None:
        self.root = root
        self.images = images

    @classmethod
    def load(cls, data_dir: Path | str) -> Catalog:
        """Read the test rows of ``data_dir``; raise on a missing folder, a malformed row or a
        missing image file."""
        root = Path(data_dir)
        if not root.is_dir():
            raise FileNotFoundError(f"dataset folder not found: {root}")
        images = {str(r["id"]): _study_image(root, r) for r in select_rows(read_index(root), "test")}
        if not images:
            raise ValueError(f"{index_path(root)} has no test-split images")
        return cls(root, images)

    def groups(self) -> list[str]:
        """The scene groups present, sorted."""
        return sorted({im.group for im in self.images.values()})

    def ids_in(self, group: str) -> list[str]:
        """Ids of the group's images, sorted (the order sampling starts from)."""
        return sorted(i for i, im in self.images.items() if im.group == group)

    def get(self, image_id: str) -> StudyImage:
        """The image with this id; StudyInputError (400) if it is malformed or unknown."""
        image = self.images.get(image_id) if ID_PATTERN.match(image_id) else None
        if image is None:
            raise StudyInputError(f"unknown image id {image_id[:80]!r}")
        return image


def _study_image(root: Path, row: dict[str, Any]) -> StudyImage:
    """One test row -> StudyImage; FileNotFoundError if its RGB file is missing."""
    path = image_path(root, row)
    if not path.is_file():
        raise FileNotFoundError(f"{index_path(root)}: image file {path} of {row['id']!r} not found")
    return StudyImage(str(row["id"]), str(row["group"]), bool(row["stable"]), path,
                      image_path(root, row, mask=True))


def check_subject(subject: object) -> str:
    """A valid subject id, or StudyInputError: 1-64 letters, digits and ``_.@-``."""
    if not isinstance(subject, str) or not subject:
        raise StudyInputError("subject is required (letters, digits, '_.@-', at most 64)")
    if not SUBJECT_PATTERN.fullmatch(subject):
        raise StudyInputError(
            f"bad subject id {subject[:80]!r}: use letters, digits, '_.@-', at most 64"
        )
    return subject


def subject_sample(catalog: Catalog, subject: str, *, per_group: int = PER_GROUP,
                   seed: int = 0) -> list[str]:
    """``per_group`` ids from every group, shuffled; a pure function of (catalog, subject, seed)."""
    digest = hashlib.sha256(f"{seed}:{subject}".encode()).digest()
    rng = np.random.default_rng(int.from_bytes(digest[:8], "little"))
    chosen: list[str] = []
    for group in catalog.groups():
        ids = catalog.ids_in(group)
        picks = rng.choice(len(ids), size=min(per_group, len(ids)), replace=False)
        chosen += [ids[int(k)] for k in sorted(picks)]
    return [chosen[int(k)] for k in rng.permutation(len(chosen))]


class Study:
    """A dataset's test split plus a rating store: what the HTTP app calls."""

    def __init__(self, catalog: Catalog, store: RatingStore, *, per_group: int = PER_GROUP,
                 seed: int = 0) -> None:
        if per_group < 1:
            raise ValueError(f"per_group must be at least 1, got {per_group}")
        self.catalog, self.store = catalog, store
        self.per_group, self.seed = per_group, seed
        # Every subject of one database gets samples drawn the same way.
        store.bind_settings({"per_group": str(per_group), "seed": str(seed)})
        lost = sorted(store.assigned_ids() - set(catalog.images))
        if lost:
            raise ValueError(f"{len(lost)} images in the samples of {store.path} are not in the "
                             f"test split of {catalog.root}, e.g. {lost[0]!r}: wrong --data?")

    def next(self, subject: object) -> dict[str, Any]:
        """The subject's next unrated image (drawing their sample on the first visit)."""
        name = check_subject(subject)
        order = self.store.assignment(name)
        if not order:
            sample = subject_sample(self.catalog, name, per_group=self.per_group, seed=self.seed)
            order = self.store.assign(name, sample)
        done = self.store.rated_ids(name)
        remaining = [i for i in order if i not in done]
        item: dict[str, Any] = {"subject": name, "total": len(order),
                                "rated": len(order) - len(remaining), "done": not remaining}
        if remaining:
            item.update(image_id=remaining[0], image_url=f"/images/{remaining[0]}.png")
        return item

    def rate(self, payload: object) -> dict[str, Any]:
        """Validate and store one rating (committed before returning), then the next item."""
        if not isinstance(payload, dict):
            raise StudyInputError("body must be a JSON object {subject, image_id, rating}")
        subject = check_subject(payload.get("subject"))
        image_id = payload.get("image_id")
        if not isinstance(image_id, str):
            raise StudyInputError("image_id must be a string")
        self.catalog.get(image_id)
        rating = _check_rating(payload.get("rating"))
        response_ms = _check_response_ms(payload.get("response_ms"))
        order = self.store.assignment(subject)
        if not order:
            raise StudyInputError(f"unknown subject {subject!r}: ask GET /api/next first")
        if image_id not in order:
            raise StudyInputError(f"image {image_id!r} is not in the sample of subject {subject!r}")
        self.store.add(subject, image_id, rating, response_ms)
        return {"accepted": True, "next": self.next(subject)}


def _check_rating(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 5:
        raise StudyInputError(f"rating must be an integer from 1 to 5, got {value!r}")
    return value


def _check_response_ms(value: object) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value <= 1e15:
        raise StudyInputError(f"response_ms must be a number from 0 to 1e15, got {value!r}")
    return int(value)
