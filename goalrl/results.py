"""Results files for recipes: ``results/<name>.json`` plus a markdown table, ours beside the paper's.

Every recipe ends with ``write_results(name, rows, ...)``. A row is one table line: a label and,
for each metric, our value and the paper's (``None`` where the paper has none). Provenance (config,
seed, goalrl version, wall time, command line) is stored with the numbers.
"""

from __future__ import annotations

import json
import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from goalrl import __version__
from goalrl.scene import atomic_write_text

RESULTS_DIR = Path("results")


@dataclass
class Row:
    """One line of a results table: ``ours[metric]`` beside ``paper[metric]``.

    ``spread`` holds an optional +- value per metric (e.g. std over seeds).
    """

    label: str
    ours: dict[str, float | None]
    paper: dict[str, float | None] = field(default_factory=dict)
    spread: dict[str, float] = field(default_factory=dict)


def write_results(
    name: str,
    rows: Sequence[Row],
    *,
    title: str,
    config: dict[str, Any],
    wall_time_s: float,
    notes: str = "",
    out_dir: Path | str = RESULTS_DIR,
    extra: dict[str, Any] | None = None,
) -> tuple[Path, Path]:
    """Write ``<out_dir>/<name>.json`` and ``<out_dir>/<name>.md``; return both paths."""
    out = Path(out_dir)
    payload = {
        "name": name,
        "title": title,
        "rows": [row.__dict__ for row in rows],
        "config": config,
        "wall_time_s": round(wall_time_s, 2),
        "provenance": provenance(),
        "notes": notes,
        "extra": extra or {},
    }
    json_path, md_path = out / f"{name}.json", out / f"{name}.md"
    atomic_write_text(json_path, json.dumps(payload, indent=2, sort_keys=True, default=float))
    atomic_write_text(md_path, markdown(rows, title=title, notes=notes, wall_time_s=wall_time_s))
    return json_path, md_path


def provenance() -> dict[str, Any]:
    """goalrl version, Python, platform, command line and time of the run."""
    return {
        "goalrl_version": __version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "argv": sys.argv,
        "time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def markdown(
    rows: Sequence[Row], *, title: str, notes: str = "", wall_time_s: float | None = None
) -> str:
    """A markdown table with one ``metric (ours)`` and ``metric (paper)`` column per metric."""
    metrics: list[str] = []
    for row in rows:
        for m in [*row.ours, *row.paper]:
            if m not in metrics:
                metrics.append(m)
    header = ["", *[f"{m} {who}" for m in metrics for who in ("(ours)", "(paper)")]]
    lines = [f"# {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [row.label]
        for m in metrics:
            cells.append(_fmt(row.ours.get(m), row.spread.get(m)))
            cells.append(_fmt(row.paper.get(m), None))
        lines.append("| " + " | ".join(cells) + " |")
    if wall_time_s is not None:
        lines += ["", f"Wall time: {wall_time_s:.1f} s."]
    if notes:
        lines += ["", notes]
    return "\n".join(lines) + "\n"


def _fmt(value: float | None, spread: float | None) -> str:
    if value is None:
        return "-"
    text = f"{value:.3f}" if abs(value) <= 1.0 else f"{value:.1f}"
    return f"{text} ± {spread:.3f}" if spread is not None else text
