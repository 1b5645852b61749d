"""`goalrl quickstart`: a short end-to-end tour that writes DIR/report.md.

Stage one: label a handful of hand-built towers with every backend and print a table.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from goalrl.scene import Block, Scene


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("quickstart", help="end-to-end tour; writes DIR/report.md")
    p.add_argument("--out", default="demo-output", help="output folder (default: demo-output)")
    p.set_defaults(func=run)


def demo_towers() -> dict[str, Scene]:
    """Hand-built towers with known answers (blocks 3 x 1 x 1 m, long side along x)."""
    size = (3.0, 1.0, 1.0)
    return {
        "centred column": Scene(tuple(Block((0, 0, 0.5 + k), size) for k in range(3))),
        "top block past edge": Scene((Block((0, 0, 0.5), size), Block((1.9, 0, 1.5), size))),
        "top block inside edge": Scene((Block((0, 0, 0.5), size), Block((1.2, 0, 1.5), size))),
    }


def label_table(backends: list[str]) -> list[dict[str, object]]:
    from goalrl.backends import make_backend

    rows: list[dict[str, object]] = []
    for name in backends:
        backend = make_backend(name)
        for tower, scene in demo_towers().items():
            t0 = time.perf_counter()
            r = backend.check_stability(scene)
            rows.append(
                {
                    "backend": name,
                    "tower": tower,
                    "stable": r.stable,
                    "max_displacement_m": round(r.max_displacement, 4),
                    "ms": round(1000 * (time.perf_counter() - t0), 1),
                }
            )
        backend.close()
    return rows


def markdown_table(rows: list[dict[str, object]]) -> str:
    if not rows:
        return ""
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(str(r[k]) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(label_table(["grid", "pymunk", "pybullet"]))
    print(table)
    report = "# goalrl quickstart\n\n## Stability labels from three backends\n\n" + table + "\n"
    (out / "report.md").write_text(report)
    print(f"wrote {out / 'report.md'}")
    return 0
