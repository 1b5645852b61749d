"""Report of the rating study: human accuracy per scene group beside the model's, as ``a/b``.

Ratings are binarized as in the paper: 1-2 say unstable, 4-5 say stable, 3 ("cannot tell") counts
as half a correct answer. The model is scored on the same (subject, image) pairs, so an image rated
by three subjects counts three times for both; it predicts stable where P(stable) >= 0.5.
Writes ``human_vs_model.md``, ``.json`` (its ``rows``/``title`` read like a recipe result) and
``.png`` (bars per group).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from goalrl.core import paper
from goalrl.core.figures import png_bytes, pyplot
from goalrl.core.io import atomic_write_bytes, atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.core.tables import markdown_table
from goalrl.study.catalog import Catalog
from goalrl.study.store import Rating, RatingStore

NAME = "human_vs_model"
TITLE = "Human subjects vs image-based model: accuracy (%) per scene group, as human/model"
ROWS = paper.HUMAN_ROWS
COLUMNS = paper.HUMAN_COLUMNS


def group_name(row: str, column: str) -> str:
    """``("4B", "Uni-2D") -> "4B-2D-Uni"``: table cell to dataset group."""
    shape, dim = column.split("-")
    return f"{row}-{dim}-{shape}"


PAPER: dict[str, tuple[float, float]] = {
    group_name(r, c): cell for r in ROWS for c, cell in zip(COLUMNS, paper.HUMAN_VS_MODEL[r], strict=True)
}


@dataclass
class GroupResult:
    """Accuracies (%) of one group over its rated pairs; ``model`` is None without predictions."""

    group: str
    ratings: int
    images: int
    subjects: int
    human: float
    model: float | None
    paper_human: float | None
    paper_model: float | None


def human_score(rating: int, stable: bool) -> float:
    """1.0 if the binarized rating matches the label, 0.5 for 'cannot tell' (3), else 0.0."""
    if rating == 3:
        return 0.5
    return 1.0 if (rating >= 4) == stable else 0.0


def score_groups(ratings: Sequence[Rating], catalog: Catalog,
                 p_stable: Mapping[str, float] | None) -> list[GroupResult]:
    """One GroupResult per group that has ratings, sorted as in the paper's table."""
    by_group: dict[str, list[Rating]] = {}
    for r in ratings:
        by_group.setdefault(catalog.get(r.image_id).group, []).append(r)
    return [_score(g, by_group[g], catalog, p_stable) for g in sorted(by_group, key=_table_order)]


def _score(group: str, rows: list[Rating], catalog: Catalog,
           p_stable: Mapping[str, float] | None) -> GroupResult:
    labels = [catalog.get(r.image_id).stable for r in rows]
    human = sum(human_score(r.rating, s) for r, s in zip(rows, labels, strict=True)) / len(rows)
    model = None
    if p_stable is not None:
        hits = [(p_stable[r.image_id] >= 0.5) == s for r, s in zip(rows, labels, strict=True)]
        model = 100.0 * sum(hits) / len(hits)
    cited = PAPER.get(group, (None, None))
    return GroupResult(group, len(rows), len({r.image_id for r in rows}),
                       len({r.subject for r in rows}), 100.0 * human, model, *cited)


def _table_order(group: str) -> tuple[int, str]:
    names = [group_name(r, c) for r in ROWS for c in COLUMNS]
    return (names.index(group), "") if group in names else (len(names), group)


def overall(results: Sequence[GroupResult]) -> GroupResult:
    """All groups together, weighted by their number of ratings."""
    n = sum(r.ratings for r in results)
    model = None
    if results and all(r.model is not None for r in results):
        model = sum((r.model or 0.0) * r.ratings for r in results) / n
    return GroupResult("all", n, sum(r.images for r in results), 0,
                       sum(r.human * r.ratings for r in results) / max(n, 1), model, None, None)


def _cell(a: float | None, b: float | None) -> str:
    if a is None:
        return "-"
    return f"{a:.1f}/" + ("-" if b is None else f"{b:.1f}")


def markdown(results: Sequence[GroupResult], *, subjects: int, model_source: str) -> str:
    """The paper's grid (blocks x shape/dimension), ours and the paper's, then a per-group list."""
    lines = [f"# {TITLE}", "", f"{subjects} subjects, {sum(r.ratings for r in results)} ratings; "
             f"model: {model_source}.", "", _grid_table(results), "", _group_table(results), "",
             "Human: 1-2 = unstable, 4-5 = stable, 3 = half correct. "
             "Model: stable iff P(stable) >= 0.5, on the same (subject, image) pairs."]
    return "\n".join(lines) + "\n"


def _grid_table(results: Sequence[GroupResult]) -> str:
    """The paper's table: one row per block count, ours and the paper's ``human/model`` per column."""
    found = {r.group: r for r in results}
    rows = []
    for row in ROWS:
        cells = [row]
        for col in COLUMNS:
            g = found.get(group_name(row, col))
            cells += [_cell(g.human, g.model) if g else "-", _cell(*PAPER[group_name(row, col)])]
        rows.append(cells)
    header = ["# blocks", *[f"{c} {who}" for c in COLUMNS for who in ("(ours)", "(paper)")]]
    return markdown_table(header, rows)


def _group_table(results: Sequence[GroupResult]) -> str:
    """One row per rated group, then all groups together."""
    rows = [[r.group, r.ratings, r.images, "" if r.group == "all" else r.subjects,
             f"{r.human:.1f}", "-" if r.model is None else f"{r.model:.1f}"]
            for r in [*results, overall(results)]]
    return markdown_table(["group", "ratings", "images", "subjects", "human %", "model %"], rows)


def write_report(results: Sequence[GroupResult], out_dir: Path, *, subjects: int,
                 model_source: str, config: dict[str, Any],
                 p_stable: Mapping[str, float] | None = None) -> dict[str, Path]:
    """Write the markdown, JSON (with the model's P(stable) per rated image) and bar plot."""
    paths = {ext: out_dir / f"{NAME}.{ext}" for ext in ("md", "json", "png")}
    total = overall(results)
    payload = {
        "name": NAME, "title": TITLE, "config": config, "provenance": provenance(),
        "subjects": subjects, "model_source": model_source, "groups": [asdict(r) for r in results],
        "overall": {"ratings": total.ratings, "human": total.human, "model": total.model},
        "model_p_stable": dict(sorted(p_stable.items())) if p_stable is not None else None,
        "rows": [{"label": r.group, "ours": {"human": r.human, "model": r.model},
                  "paper": {"human": r.paper_human, "model": r.paper_model}, "spread": {}}
                 for r in results],
    }
    atomic_write_text(paths["json"], json.dumps(payload, indent=2, sort_keys=True))
    atomic_write_text(paths["md"], markdown(results, subjects=subjects, model_source=model_source))
    atomic_write_bytes(paths["png"], bar_plot(results))
    return paths


def bar_plot(results: Sequence[GroupResult]) -> bytes:
    """PNG bytes: human and model accuracy per group, the paper's values as markers."""
    xs = list(range(len(results)))
    fig, ax = pyplot().subplots(figsize=(max(6.0, 0.6 * len(xs) + 2), 4.0))
    ax.bar([x - 0.2 for x in xs], [r.human for r in results], 0.4, label="human (ours)")
    if any(r.model is not None for r in results):
        ax.bar([x + 0.2 for x in xs], [r.model or 0.0 for r in results], 0.4, label="model (ours)")
    paper = [(x, r.paper_human, r.paper_model or 0.0) for x, r in zip(xs, results, strict=True)
             if r.paper_human is not None]
    ax.scatter([x - 0.2 for x, _, _ in paper], [h for _, h, _ in paper], c="k", marker="_",
               s=200, label="paper")
    ax.scatter([x + 0.2 for x, _, _ in paper], [m for _, _, m in paper], c="k", marker="_", s=200)
    ax.set_xticks(xs, [r.group for r in results], rotation=60, ha="right", fontsize=8)
    ax.set_ylim(0, 105)
    ax.set_ylabel("accuracy (%)")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return png_bytes(fig, dpi=100, metadata={"Software": None})


def open_store(db: Path) -> RatingStore:
    """The existing study database (a report never creates one)."""
    if not Path(db).is_file():
        raise FileNotFoundError(f"study database not found: {db}")
    return RatingStore(db)
