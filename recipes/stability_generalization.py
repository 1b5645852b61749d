"""Generalization experiment (paper, "Prediction Performance"): train on all 16 groups, test on each.

One model on RGB and one on foreground masks (the paper's switch for real images, "comparable
results"), both trained on the train split of all 16 scene groups and tested on each group's test
split. ``--curve 50,150`` also trains RGB models on fewer training scenes per group, to show what
more synthetic data buys (plot in results/stability_generalization_curve.png). Writes
results/stability_generalization.json and .md with the paper's accuracies beside ours.

    python recipes/stability_generalization.py --scale smoke|default|paper [--curve N,N]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from goalrl.core.figures import pyplot, save_png
from goalrl.core.results import Row, write_results
from goalrl.experiments.stability_recipes import (
    PAPER_GENERAL,
    Spec,
    ensure_data,
    paper_value,
    percent,
    recipe_config,
    scale_of,
    stability_parser,
    train_many,
)
from goalrl.towers.sampling import SCENE_GROUPS

NAME = "stability_generalization"


def main(argv: list[str] | None = None) -> int:
    args, curve = _parse(argv)
    scale = scale_of(args)
    start = time.perf_counter()
    data = ensure_data(args, scale)
    specs = [Spec("rgb", None, None, scale.epochs), Spec("mask", None, None, scale.epochs, True)]
    specs += [Spec(f"rgb-n{n}", None, None, scale.epochs, train_per_group=n) for n in curve]
    rgb, mask, *smaller = train_many(args, data, NAME, specs)
    groups = [g for g in SCENE_GROUPS if g in rgb["accuracy_per_group"]]
    rows = [_row(g, rgb, mask) for g in groups]
    rows.append(_mean_row(rows))
    points = {scale.per_group // 2: rgb, **dict(zip(curve, smaller, strict=True))}
    if curve:
        _plot_curve(points, args.results / f"{NAME}_curve.png")
    for row in rows:
        print(f"{row.label:<14} RGB {row.ours['RGB']:5.1f}  mask {row.ours['mask']:5.1f}  "
              f"paper {row.paper['RGB']}")
    write_results(
        NAME, rows, title="Generalization: one model for all 16 groups, test accuracy (%) per group",
        config={**recipe_config(args, scale, data), "curve": curve},
        wall_time_s=time.perf_counter() - start, notes=_notes(scale), out_dir=args.results,
        extra={"train_time_s": {"rgb": rgb["train_time_s"], "mask": mask["train_time_s"]},
               "history": {"rgb": rgb["history"], "mask": mask["history"]},
               "curve": {str(n): {"accuracy": r["accuracy"],
                                  "accuracy_per_group": r["accuracy_per_group"]}
                         for n, r in sorted(points.items())}},
    )
    return 0


def _parse(argv: list[str] | None) -> tuple:
    p = stability_parser(__doc__.splitlines()[0])
    p.add_argument("--curve", default="",
                   help="comma-separated smaller train scenes per group (an accuracy-vs-data curve)")
    args = p.parse_args(argv)
    return args, [int(x) for x in args.curve.split(",") if x.strip()]


def _row(group: str, rgb: dict, mask: dict) -> Row:
    ours = {
        "RGB": percent(rgb["accuracy_per_group"][group]),
        "mask": percent(mask["accuracy_per_group"][group]),
        "majority": percent(rgb["majority_baseline_per_group"][group]),
    }
    return Row(group, ours, {"RGB": paper_value(PAPER_GENERAL, group)})


def _mean_row(rows: list[Row]) -> Row:
    def mean(values: list) -> float:
        return round(sum(values) / len(values), 1)

    ours = {m: mean([r.ours[m] for r in rows]) for m in ("RGB", "mask", "majority")}
    return Row("mean of groups", ours, {"RGB": mean([r.paper["RGB"] for r in rows])})


def _plot_curve(points: dict[int, dict], path: Path) -> None:
    """Mean and per-block-count accuracy against training scenes per group."""
    plt = pyplot()

    ns = sorted(points)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(ns, [100 * points[n]["accuracy"] for n in ns], "ko-", label="all groups")
    for blocks in ("4B", "6B", "10B", "14B"):
        accs = [_mean_blocks(points[n], blocks) for n in ns]
        ax.plot(ns, accs, "o--", label=blocks, alpha=0.7)
    ax.set_xscale("log")
    ax.set_xlabel("training scenes per group")
    ax.set_ylabel("test accuracy (%)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save_png(fig, path, dpi=110, bbox_inches="tight")


def _mean_blocks(report: dict, blocks: str) -> float:
    accs = [a for g, a in report["accuracy_per_group"].items() if g.startswith(blocks + "-")]
    return 100 * sum(accs) / len(accs)


def _notes(scale) -> str:
    return (
        f"Trained from scratch ({scale.image_size} px input, {scale.epochs} epochs) on "
        f"{scale.per_group // 2} train scenes per group x 16 groups; tested on the other "
        f"{scale.per_group - scale.per_group // 2} per group. The paper: VGG fine-tuned from "
        "ImageNet on 800 px renders, 500 train scenes per group. 'mask' = the same network on "
        "foreground masks (1 channel); the paper gives no per-group table for masks. 'majority' = "
        "always guessing the group's more common label."
    )


if __name__ == "__main__":
    sys.exit(main())
