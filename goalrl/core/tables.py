"""The one markdown table writer: a header line, a ``|---|`` rule, one line per row.

Every table goalrl writes (recipe results, the README section, reports, the study, benchmarks)
goes through ``markdown_table``; callers format their own cells. ``records_table`` is the same
table for a list of dicts (keys of the first one are the columns).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence


def markdown_table(header: Sequence[object], rows: Iterable[Sequence[object]]) -> str:
    """``| a | b |`` lines: the header, the rule, then each row; cells are ``str()``-ed as given.

    No trailing newline.
    """
    lines = [_line(header), "|" + "---|" * len(header)]
    lines += [_line(row) for row in rows]
    return "\n".join(lines)


def records_table(records: Sequence[Mapping[str, object]]) -> str:
    """A table of ``records`` (columns: the first record's keys); floats as ``.3f``, None empty."""
    if not records:
        return "_(no rows)_"
    keys = list(records[0])
    return markdown_table(keys, [[cell(r.get(k)) for k in keys] for r in records])


def cell(value: object) -> str:
    """A table cell: floats with three decimals, None as an empty cell, anything else ``str()``."""
    if isinstance(value, float):
        return f"{value:.3f}"
    return "" if value is None else str(value)


def _line(cells: Sequence[object]) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"
