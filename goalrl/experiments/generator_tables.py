"""The stability tables on both tower generators, side by side with the paper's.

The recipes write their tables on the default (dropper) data to ``results/``; the same recipes run
on a column dataset with ``--data``/``--natural-data``/``--results results/column`` write the same
tables there (one camera, code, scale and seeds: only the towers differ). This module reads both
folders and writes one markdown file that puts, per cell, the paper's number beside the dropper's
and the column's, with the front-view ceilings of each generator's 3D groups and how many cells
reach the paper::

    python -m goalrl.experiments.generator_tables            # writes results/column/comparison.md
    python -m goalrl.experiments.generator_tables --check    # exit 1 if that file is out of date
    python -m goalrl.experiments.generator_tables --cameras  # results/group-camera/comparison.md:
                                                             # the fixed camera beside the group one

Nothing is computed here but the merge: every number comes from a results JSON, whose provenance
line is repeated under its table.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from goalrl.core.io import atomic_write_text
from goalrl.core.results import format_cell, provenance_line, run_line
from goalrl.core.tables import markdown_table

DROPPER_DIR = Path("results")
COLUMN_DIR = Path("results/column")
OUT_NAME = "comparison.md"
CEILING = "front-view ceiling"
SUMMARY_PREFIX = "mean"  # a summary row ("mean of groups"), not a cell

__all__ = ["TABLES", "Table", "comparison", "main"]


@dataclass(frozen=True)
class Table:
    """One results file to compare: its name, our metric, and the paper's metric beside it (the
    same one unless given)."""

    name: str
    metric: str
    paper_metric: str | None = None

    @property
    def paper_key(self) -> str:
        return self.paper_metric or self.metric


TABLES = (
    Table("stability_intra_group", "accuracy"),
    Table("stability_cross_group", "accuracy"),
    Table("stability_generalization", "RGB"),
    Table("stability_natural_rate", "natural, prior-corrected", paper_metric="natural"),
    Table("stability_cam", "pearson"),
)
GENERATOR_INTRO = ("Per cell: the paper's number, ours on dropper towers (`{dropper}/`, the default generator) "
         "and ours on column towers (`{column}/`), by the same recipe, camera, scale and seeds, both "
         "by the code of this checkout (`python -m goalrl.results --check` verifies each file); "
         "each table names its metric. '± x': std over training seeds (CAM: standard error "
         "over scenes). 'ceiling' (3D groups): the front-view ceiling of that generator's test split "
         "(100 % minus the towers that fall only in depth). 'Reach the paper' counts the cells at or "
         "above the paper's number (summary rows left out).")
CAMERA_DIR = Path("results/group-camera")
CAMERA_INTRO = ("Per cell: the paper's number, ours through the fixed camera (`{dropper}/`, one "
                "scale for every group: datasets and tables made before the group camera) and "
                "through the group camera (`{column}/`, one scale per group: the default, "
                "`goalrl.towers.framing`), by the same recipe, towers (dropper, seed 0), scale and "
                "seeds: only the camera differs. Both by the code of this checkout (`python -m "
                "goalrl.results --check` verifies each file); each table names its metric. '± x': "
                "std over training seeds (CAM: standard error over scenes). 'ceiling' (3D groups): "
                "the front-view ceiling of the test split (the same towers under both cameras). "
                "'Reach the paper' counts the cells at or above the paper's number (summary rows "
                "left out).")


@dataclass(frozen=True)
class Pair:
    """Two results folders to put side by side: their column names, title, intro, command."""

    names: tuple[str, str]
    title: str
    intro: str
    command: str


GENERATORS_PAIR = Pair(("dropper", "column"), "Stability tables on both tower generators",
                       GENERATOR_INTRO, "python -m goalrl.experiments.generator_tables")
CAMERAS_PAIR = Pair(("fixed camera", "group camera"), "Stability tables through both cameras",
                    CAMERA_INTRO, "python -m goalrl.experiments.generator_tables --cameras")


def comparison(dropper: Path = DROPPER_DIR, column: Path = COLUMN_DIR,
               pair: Pair = GENERATORS_PAIR) -> str:
    """The markdown of every table in ``TABLES`` found in both folders (a missing one is named)."""
    parts = [f"# {pair.title}", "", pair.intro.format(dropper=dropper, column=column), "",
             f"Regenerate: `{pair.command}`.", ""]
    for spec in TABLES:
        files = [Path(dropper) / f"{spec.name}.json", Path(column) / f"{spec.name}.json"]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            parts += [f"## {spec.name}", "", f"Not run yet: {', '.join(missing)}.", ""]
            continue
        first, second = (json.loads(f.read_text()) for f in files)
        parts += _section(spec, first, second, pair.names)
    return "\n".join(parts)


def _section(spec: Table, drop: dict[str, Any], col: dict[str, Any],
             names: tuple[str, str] = GENERATORS_PAIR.names) -> list[str]:
    rows_d, rows_c = _rows(drop), _rows(col)
    labels = [label for label in rows_d if label in rows_c]
    ceilings = any(rows_d[lb]["ours"].get(CEILING) is not None for lb in labels)
    header = ["", "paper", *names] + ([f"ceiling {names[0]}", f"ceiling {names[1]}"]
                                      if ceilings else [])
    values = [r["ours"].get(spec.metric) for rows in (rows_d, rows_c) for r in rows.values()]
    wide = any(v is not None and abs(v) > 1 for v in values)  # percent (1 decimal) or fraction (3)
    body = []
    for label in labels:
        d, c = rows_d[label], rows_c[label]
        line = [label, format_cell(d["paper"].get(spec.paper_key), None, wide), _cell(d, spec.metric, wide),
                _cell(c, spec.metric, wide)]
        if ceilings:
            line += [format_cell(d["ours"].get(CEILING), None, True), format_cell(c["ours"].get(CEILING), None, True)]
        body.append(line)
    metric = spec.metric + (f"; the paper's: {spec.paper_metric}" if spec.paper_metric else "")
    return [f"## {drop['title']}", "", f"Metric: {metric}.", "", markdown_table(header, body), "",
            _reach(spec, [rows_d[lb] for lb in labels], [rows_c[lb] for lb in labels], names), "",
            f"{names[0].capitalize()}: {run_line(drop)} {provenance_line(drop)} Data: `{_data(drop)}`.", "",
            f"{names[1].capitalize()}: {run_line(col)} {provenance_line(col)} Data: `{_data(col)}`.", ""]


def _reach(spec: Table, drop: Sequence[dict[str, Any]], col: Sequence[dict[str, Any]],
           names: tuple[str, str] = GENERATORS_PAIR.names) -> str:
    """``Reach the paper: dropper k / n cells, column m / n.`` over the rows the paper reports
    (summary rows such as "mean of groups" left out)."""
    def count(rows: Sequence[dict[str, Any]]) -> tuple[int, int]:
        pairs = [(r["ours"].get(spec.metric), p["paper"].get(spec.paper_key))
                 for r, p in zip(rows, drop, strict=True) if not r["label"].startswith(SUMMARY_PREFIX)]
        pairs = [(o, q) for o, q in pairs if o is not None and q is not None]
        return sum(o >= q for o, q in pairs), len(pairs)

    (kd, n), (kc, _) = count(drop), count(col)
    if n == 0:
        return "The paper has no number in this table."
    return f"Reach the paper: {names[0]} {kd} / {n} cells, {names[1]} {kc} / {n}."


def _rows(data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {row["label"]: row for row in data["rows"]}


def _cell(row: dict[str, Any], metric: str, wide: bool) -> str:
    return format_cell(row["ours"].get(metric), row.get("spread", {}).get(metric), wide)


def _data(data: dict[str, Any]) -> str:
    return str((data.get("config") or {}).get("data", "not recorded"))


def main(argv: Sequence[str] | None = None) -> int:
    """Write (or, with ``--check``, verify) ``<column>/comparison.md`` (``--cameras``:
    ``results/group-camera/comparison.md``, the two cameras); run from the repo root."""
    p = argparse.ArgumentParser(prog="python -m goalrl.experiments.generator_tables",
                                description=__doc__.splitlines()[0])
    p.add_argument("--dropper", type=Path, default=DROPPER_DIR, help="results of the dropper data")
    p.add_argument("--column", type=Path, default=None,
                   help=f"results of the column data (default {COLUMN_DIR}; with --cameras, "
                        f"of the group camera, default {CAMERA_DIR})")
    p.add_argument("--cameras", action="store_true",
                   help="compare the fixed camera's tables (--dropper) with the group camera's")
    p.add_argument("--check", action="store_true", help="exit 1 if the file is not current")
    args = p.parse_args(argv)
    pair = CAMERAS_PAIR if args.cameras else GENERATORS_PAIR
    second = args.column or (CAMERA_DIR if args.cameras else COLUMN_DIR)
    out, text = second / OUT_NAME, comparison(args.dropper, second, pair)
    if args.check:
        current = out.is_file() and out.read_text() == text
        print(f"{out}: {'current' if current else 'out of date (rerun without --check)'}")
        return 0 if current else 1
    atomic_write_text(out, text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
