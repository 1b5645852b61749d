"""Results files for recipes: ``results/<name>.json`` plus a markdown table, ours beside the paper's.

Every recipe ends with ``write_results(name, rows, ...)``. A row is one table line: a label and,
for each metric, our value and the paper's (``None`` where the paper has none). Provenance (config,
seeds, scale, wall time, command line, git commit, the hash of the code that ran) is stored with
the numbers (``goalrl.core.provenance``). ``render`` turns a results file into its markdown: the
table WITH its notes and provenance, one code path for ``results/<name>.md`` and the README.

``python -m goalrl.results`` (``goalrl/results.py``) rewrites the README section; ``--render-md``
rewrites every ``results/*.md`` from its JSON; ``--check`` (``goalrl.core.results_check``) verifies
each results file against today's code, by its code hash or by replaying its behaviour fingerprint.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import clear_noted, provenance
from goalrl.core.tables import markdown_table

RESULTS_DIR = Path("results")
LEGACY_FILE = "LEGACY.txt"  # results files written before code hashes, allowed by name
# An RL table's success rate: the paper's best test epoch, then what a run ends with.
SR_COLUMNS = ("SR", "final SR", "last-10 SR")
SR_NOTE = ("SR of a training run: its best test epoch (the paper's metric, an optimistic pick of "
           "the best of many noisy epochs); final SR: its last test epoch; last-10 SR: the mean of "
           "its last 10 test epochs; ± std over seeds (none with one seed) unless the notes say "
           "otherwise. '-': not in this results file (made before the column existed) or not a "
           "training run.")
NO_PROVENANCE = "no provenance (written before code hashes; rerun its recipe to verify)"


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
    """Write ``<out_dir>/<name>.json`` and ``<out_dir>/<name>.md``; return both paths.

    ``config`` should name the scale and the seed(s); the markdown is ``render`` of the JSON.
    """
    out = Path(out_dir)
    payload = {
        "name": name,
        "title": title,
        "rows": [row.__dict__ for row in rows],
        "columns": _metrics(rows),  # the reading order (the JSON's keys are sorted)
        "config": config,
        "wall_time_s": round(wall_time_s, 2),
        "provenance": provenance(),
        "notes": notes,
        "extra": extra or {},
    }
    json_path, md_path = out / f"{name}.json", out / f"{name}.md"
    text = json.dumps(payload, indent=2, sort_keys=True, default=float)
    atomic_write_text(json_path, text)
    atomic_write_text(md_path, render(json.loads(text)))
    clear_noted()  # the cells noted so far belong to this file
    return json_path, md_path


def render(data: dict[str, Any], heading: str = "#") -> str:
    """A results file's markdown: title, table, run line (scale, seeds, wall time), notes, the
    SR columns' meaning (RL tables) and its provenance."""
    rows = [Row(**r) for r in data["rows"]]
    lines = [f"{heading} {data['title']}", "", table(rows, data.get("columns")), "", run_line(data)]
    if data.get("notes"):
        lines += ["", data["notes"]]
    if data.get("annotations"):
        lines += ["", annotations_text(data["annotations"])]
    if any(m in SR_COLUMNS for m in _metrics(rows)):
        lines += ["", SR_NOTE]
    lines += ["", provenance_line(data)]
    return "\n".join(lines) + "\n"


def annotations_text(annotations: Sequence[dict[str, Any]]) -> str:
    """The corrections added to a file's notes after its run (``annotate``), dated."""
    items = " ".join(f"({i}, {a['time_utc'][:10]}) {a['text']}" for i, a in
                     enumerate(annotations, 1))
    return f"Annotations, added after the run (they correct its notes; the numbers are the run's): {items}"


def annotate(path: Path | str, text: str) -> dict[str, Any]:
    """Add a dated correction of the notes to the results file ``path`` (JSON and markdown); the
    numbers, notes and provenance stay as the run wrote them. The entry added."""
    path = Path(path)
    data = _load(path)
    if not text.strip():
        raise ValueError("an annotation needs a text")
    entry = {"time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "text": text.strip()}
    data["annotations"] = [*data.get("annotations", []), entry]
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True, default=float))
    atomic_write_text(path.with_suffix(".md"), render(data))
    return entry


def table(rows: Sequence[Row], columns: Sequence[str] | None = None) -> str:
    """The table: per metric ``(ours)`` and, when the paper reports it for some row, ``(paper)``.

    An RL table (one with SR) always shows all ``SR_COLUMNS`` first, '-' where a value is missing.
    A column is in percent (one decimal) when any of its values exceeds 1, else three decimals.
    """
    metrics = _metrics(rows, columns)
    cols: list[tuple[str, str]] = []
    for m in metrics:
        cols.append((m, "ours"))
        if any(row.paper.get(m) is not None for row in rows):
            cols.append((m, "paper"))
    wide = {m: any(abs(v) > 1.0 for row in rows for v in (row.ours.get(m), row.paper.get(m))
                   if v is not None) for m in metrics}
    header = ["", *[f"{m} ({who})" for m, who in cols]]
    body = [[row.label, *[format_cell(row.ours.get(m), row.spread.get(m), wide[m]) if who == "ours"
                          else format_cell(row.paper.get(m), None, wide[m]) for m, who in cols]]
            for row in rows]
    return markdown_table(header, body)


def _metrics(rows: Sequence[Row], columns: Sequence[str] | None = None) -> list[str]:
    """The metrics in reading order: ``columns`` (a results file's recorded order) first, then
    the rest in the order the rows name them; the SR columns lead an RL table."""
    found: list[str] = [m for m in columns or () if any(m in r.ours or m in r.paper for r in rows)]
    for row in rows:
        for m in [*row.ours, *row.paper]:
            if m not in found:
                found.append(m)
    if "SR" in found:
        found = [*SR_COLUMNS, *[m for m in found if m not in SR_COLUMNS]]
    return found


def format_cell(value: float | None, spread: float | None, wide: bool) -> str:
    """A table cell: ``-`` for None, else the value with one decimal (``wide``, percent) or three,
    and ``± spread`` when given."""
    if value is None:
        return "-"
    digits = 1 if wide else 3
    text = f"{value:.{digits}f}"
    return f"{text} ± {spread:.{digits}f}" if spread is not None else text


def run_line(data: dict[str, Any]) -> str:
    """``Scale S, seeds 0, 1, 2; wall time T s.`` from the recorded config."""
    recorded = data.get("config")
    config: dict[str, Any] = recorded if isinstance(recorded, dict) else {}
    seeds = config.get("seeds", config.get("seed"))
    parts = [f"Scale {config['scale']}" if "scale" in config else "Scale not recorded"]
    if seeds is not None:
        seed_list = seeds if isinstance(seeds, list) else [seeds]
        parts.append(f"seed{'s' if len(seed_list) != 1 else ''} {', '.join(map(str, seed_list))}")
    wall = data.get("wall_time_s")
    tail = f"; wall time {wall:.1f} s." if isinstance(wall, int | float) else "."
    return ", ".join(parts) + tail


def provenance_line(data: dict[str, Any]) -> str:
    """Which code made the file: commit (dirty?), code hash and file count, or that it is legacy."""
    prov = data.get("provenance") or {}
    code = prov.get("code")
    if not isinstance(code, dict):
        return f"Provenance: {NO_PROVENANCE}."
    git = prov.get("git") or {}
    commit = (git.get("commit") or "no git")[:10] + (" (dirty)" if git.get("dirty") else "")
    return (f"Provenance: commit {commit}, code sha256 {str(code.get('sha256'))[:12]} over "
            f"{len(code.get('files') or {})} files, written {prov.get('time_utc')}"
            f"{_fingerprint_part(data)}; `python -m goalrl.results --check` verifies them.")


def _fingerprint_part(data: dict[str, Any]) -> str:
    entry = data.get("fingerprint")
    return f", behaviour fingerprint {str(entry.get('sha256'))[:12]}" if isinstance(entry, dict) else ""


README_BEGIN = "<!-- results:begin (generated by `python -m goalrl.results`; do not edit) -->"
README_END = "<!-- results:end -->"
_BEGIN_PREFIX = "<!-- results:begin"


def _load(path: Path) -> dict[str, Any]:
    data = json.loads(path.read_text())
    if not isinstance(data, dict) or "rows" not in data or "title" not in data:
        raise ValueError(f"{path}: not a results file (no 'rows' / 'title')")
    return data


def summary(results_dir: Path | str = RESULTS_DIR) -> str:
    """Every results file in ``results_dir``, rendered with its notes, one section each, sorted."""
    parts = [render(_load(path), heading="###") for path in sorted(Path(results_dir).glob("*.json"))]
    return "\n".join(parts) if parts else "_No recipe results yet._\n"


def render_md(results_dir: Path | str = RESULTS_DIR) -> list[Path]:
    """Rewrite each ``<name>.md`` from its ``<name>.json`` (the JSON untouched); the changed ones."""
    changed = []
    for path in sorted(Path(results_dir).glob("*.json")):
        md, text = path.with_suffix(".md"), render(_load(path))
        if not md.is_file() or md.read_text() != text:
            atomic_write_text(md, text)
            changed.append(md)
    return changed


def update_readme(readme: Path | str = "README.md", results_dir: Path | str = RESULTS_DIR) -> bool:
    """Rewrite the generated results section of the README; return True when it changed."""
    path = Path(readme)
    text = path.read_text()
    if _BEGIN_PREFIX not in text or README_END not in text:
        raise ValueError(f"{path} has no results section markers")
    head, rest = text.split(_BEGIN_PREFIX, 1)
    _, tail = rest.split(README_END, 1)
    new = f"{head}{README_BEGIN}\n{summary(results_dir)}{README_END}{tail}"
    if new != text:
        atomic_write_text(path, new)
    return new != text
