"""A small report writer: sections of markdown with figures, saved as report.md and report.html.

The HTML is a faithful rendering of the subset of markdown the reports use (headings, paragraphs,
pipe tables, images, fenced code), so a report opens in any browser with no extra package.
Tables in the sections come from ``goalrl.core.tables``.
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass, field
from pathlib import Path

from goalrl.core.io import atomic_write_text

_IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)]+)\)")
_STYLE = (
    "body{font-family:system-ui,sans-serif;max-width:60rem;margin:2rem auto;padding:0 1rem;"
    "line-height:1.45}table{border-collapse:collapse;margin:1rem 0}td,th{border:1px solid #ccc;"
    "padding:.25rem .6rem;text-align:right}th{background:#f3f3f3}img{max-width:100%}"
    "pre{background:#f6f6f6;padding:.6rem;overflow-x:auto}"
)


@dataclass
class Report:
    """An ordered list of markdown sections under one title."""

    title: str
    sections: list[str] = field(default_factory=list)

    def add(self, heading: str, body: str) -> None:
        self.sections.append(f"## {heading}\n\n{body.strip()}\n")

    def markdown(self) -> str:
        return f"# {self.title}\n\n" + "\n".join(self.sections)

    def save(self, out_dir: Path) -> tuple[Path, Path]:
        """Write ``report.md`` and ``report.html`` into ``out_dir``; return both paths."""
        md_path, html_path = out_dir / "report.md", out_dir / "report.html"
        text = self.markdown()
        atomic_write_text(md_path, text)
        atomic_write_text(html_path, to_html(text, self.title))
        return md_path, html_path


def to_html(text: str, title: str) -> str:
    """Render the report markdown subset as a standalone HTML page."""
    body: list[str] = []
    blocks = re.split(r"\n\s*\n", text.strip())
    for block in blocks:
        body.append(_block_html(block.strip()))
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"<style>{_STYLE}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n"
    )


def _block_html(block: str) -> str:
    if block.startswith("```"):
        code = "\n".join(block.splitlines()[1:-1])
        return f"<pre><code>{html.escape(code)}</code></pre>"
    heading = re.match(r"^(#{1,6}) (.*)$", block)
    if heading and "\n" not in block:
        level = len(heading.group(1))
        return f"<h{level}>{_inline(heading.group(2))}</h{level}>"
    if block.startswith("|"):
        return _table_html(block.splitlines())
    return f"<p>{_inline(block)}</p>"


def _table_html(lines: list[str]) -> str:
    def cells(line: str) -> list[str]:
        return [c.strip() for c in line.strip().strip("|").split("|")]

    head = "".join(f"<th>{_inline(c)}</th>" for c in cells(lines[0]))
    rows = [
        "<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in cells(line)) + "</tr>"
        for line in lines[2:]
    ]
    return f"<table><tr>{head}</tr>" + "".join(rows) + "</table>"


def _inline(text: str) -> str:
    out = html.escape(text)
    out = _IMAGE.sub(lambda m: f"<img alt='{m.group(1)}' src='{m.group(2)}'>", out)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", out)
