"""The camera study (ours, issue 34): the views recipe over several seeds, merged into one table.

``recipes/stability_views.py`` trains one model per (view, group) on one seed's towers. Run it
once per seed into ``<study>/s<seed>/`` (its own dataset, split and training seed each), then this
module reads every ``s*/stability_views.json`` there and writes ``<study>/study.md`` and
``study.png``: per group and view the mean accuracy over seeds ± their std, the mean over the
groups per view, how often each view is the best of a group, and the share of towers that stay
off the image border::

    python -m goalrl.experiments.camera_study            # writes results/camera-study/study.md
    python -m goalrl.experiments.camera_study --check    # exit 1 if that file is out of date

Nothing is computed here but means and stds of the files' numbers; every file's provenance line
is repeated under the table.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from goalrl.core.io import atomic_write_text
from goalrl.core.results import format_cell, provenance_line, run_line
from goalrl.core.tables import markdown_table

STUDY_DIR = Path("results/camera-study")
SOURCE = "stability_views.json"
# the views recipe names the fixed camera's own view (e12-full) "intra-group", as the tables made
# before the group camera; here every view keeps its camera's name
LABELS = {"intra-group": "e12-full (fixed camera)", "e12-own": "e12-own (group camera, default)"}
NOT_VIEWS = ("front-view ceiling", "majority")

__all__ = ["load_seeds", "main", "study"]


def load_seeds(folder: Path) -> list[dict[str, Any]]:
    """The views recipe's results of every seed under ``folder`` (``s<seed>/``), by seed."""
    files = sorted(folder.glob(f"s*/{SOURCE}"), key=lambda f: int(f.parent.name[1:]))
    if not files:
        raise SystemExit(f"camera_study: error: no s<seed>/{SOURCE} under {folder}")
    runs = [json.loads(f.read_text()) for f in files]
    groups = {tuple(r["config"]["groups"]) for r in runs}
    views = {tuple(_views(r)) for r in runs}
    if len(groups) != 1 or len(views) != 1:
        raise SystemExit(f"camera_study: error: the seeds under {folder} ran other groups or views")
    return runs


def _views(run: dict[str, Any]) -> list[str]:
    """The table's view columns, in the recipe's order."""
    cols = [c for c in run["columns"] if c not in NOT_VIEWS and not c.endswith("(paper)")]
    return [c.removesuffix(" (ours)") for c in cols]


def _cells(runs: Sequence[dict[str, Any]], view: str) -> dict[str, list[float]]:
    """Per group, the view's accuracy in each seed."""
    return {row["label"]: [r["rows"][i]["ours"][view] for r in runs]
            for i, row in enumerate(runs[0]["rows"])}


def _mean_std(values: Sequence[float]) -> tuple[float, float | None]:
    return statistics.fmean(values), statistics.stdev(values) if len(values) > 1 else None


def study(folder: Path = STUDY_DIR) -> tuple[str, dict[str, Any]]:
    """The study's markdown and the merged numbers (``means``: view -> group -> (mean, std))."""
    runs = load_seeds(folder)
    views, groups = _views(runs[0]), [row["label"] for row in runs[0]["rows"]]
    per_view = {v: _cells(runs, v) for v in views}
    means = {v: {g: _mean_std(per_view[v][g]) for g in groups} for v in views}
    in_view = {v: {g: min(r["extra"]["in_view"].get(_view_name(v), {}).get(g, 1.0) for r in runs)
                   for g in groups} for v in views}
    header = ["group", *[LABELS.get(v, v) for v in views], "intra-group (paper)", "majority"]
    body = [[g, *[format_cell(*means[v][g], True) for v in views],
             format_cell(runs[0]["rows"][i]["paper"].get("intra-group"), None, True),
             format_cell(runs[0]["rows"][i]["ours"].get("majority"), None, True)]
            for i, g in enumerate(groups)]
    for name, picked in (("mean of groups", groups), ("mean of 3D groups", [g for g in groups if "3D" in g]),
                         ("mean of 2D groups", [g for g in groups if "2D" in g])):
        if picked:
            body.append([name, *[format_cell(*_mean_std([statistics.fmean(per_view[v][g][s] for g in picked)
                                                         for s in range(len(runs))]), True)
                                 for v in views], "-", "-"])
    wins = {v: sum(max(views, key=lambda w: means[w][g][0]) == v for g in groups) for v in views}
    border = [[g, *[f"{in_view[v][g]:.3f}" for v in views]] for g in groups]
    seeds = [r["config"]["seed"] for r in runs]
    parts = [
        "# Camera study (ours): intra-group accuracy (%) per view, mean ± std over seeds", "",
        f"The views recipe run once per seed ({', '.join(map(str, seeds))}: each seed its own "
        "towers, split and training), one model per view and group; '± x' is the std over the "
        "seeds. View names: e<elevation, degrees>-own = the group camera's scale (one per group) "
        "from that elevation; e12-full = the fixed camera (one scale for every group, 38 m "
        "across); e12-w16m = a 16 m window (one scale for these groups). Mean rows: each seed's "
        "mean over the groups, then mean ± std over the seeds.", "",
        markdown_table(header, body), "",
        "Best view of a group (by the mean over seeds): "
        + ", ".join(f"{LABELS.get(v, v)} {wins[v]}" for v in views) + ".", "",
        "Share of towers off the image border (the lowest over the seeds):", "",
        markdown_table(["group", *[LABELS.get(v, v) for v in views]], border), "",
        "Regenerate: `python -m goalrl.experiments.camera_study`.", "",
        *[f"Seed {s}: {run_line(r)} {provenance_line(r)}" for s, r in zip(seeds, runs, strict=True)], "",
    ]
    return "\n".join(parts), {"views": views, "groups": groups, "means": means, "seeds": seeds}


def _view_name(column: str) -> str:
    return "e12-full" if column == "intra-group" else column


def plot(merged: dict[str, Any], path: Path) -> Path:
    """A bar per view and group (mean over seeds, std as the error bar)."""
    from goalrl.core.figures import pyplot, save_png

    plt = pyplot()
    views, groups, means = merged["views"], merged["groups"], merged["means"]
    fig, ax = plt.subplots(figsize=(9, 3.6))
    width = 0.8 / len(views)
    for k, view in enumerate(views):
        xs = [i + (k - (len(views) - 1) / 2) * width for i in range(len(groups))]
        ax.bar(xs, [means[view][g][0] for g in groups], width,
               yerr=[means[view][g][1] or 0.0 for g in groups], capsize=2, label=LABELS.get(view, view))
    ax.axhline(50.0, color="grey", lw=0.8, ls="--")
    ax.set_xticks(range(len(groups)), groups)
    ax.set_ylim(40, 100)
    ax.set_ylabel("test accuracy (%)")
    ax.set_title(f"Camera study: mean ± std over seeds {', '.join(map(str, merged['seeds']))}")
    ax.legend(fontsize=7, ncol=len(views), loc="upper center", bbox_to_anchor=(0.5, -0.1))
    return save_png(fig, path, dpi=110, bbox_inches="tight")


def main(argv: Sequence[str] | None = None) -> int:
    """Write (or, with ``--check``, verify) ``<study>/study.md`` and its figure."""
    p = argparse.ArgumentParser(prog="python -m goalrl.experiments.camera_study",
                                description=__doc__.splitlines()[0])
    p.add_argument("--study", type=Path, default=STUDY_DIR, help="folder of the s<seed>/ runs")
    p.add_argument("--check", action="store_true", help="exit 1 if study.md is not current")
    args = p.parse_args(argv)
    text, merged = study(args.study)
    out = args.study / "study.md"
    if args.check:
        current = out.is_file() and out.read_text() == text
        print(f"{out}: {'current' if current else 'out of date (rerun without --check)'}")
        return 0 if current else 1
    atomic_write_text(out, text)
    plot(merged, args.study / "study.png")
    print(f"wrote {out} and {args.study / 'study.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
