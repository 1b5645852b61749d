"""Generalization experiment (paper, "Prediction Performance"): train on all 16 groups, test on each.

One model on RGB and one on foreground masks (the paper's switch for real images, "comparable
results"), both trained on the train split of all 16 scene groups and tested on each group's test
split. ``--train-seeds 0,1,2`` trains both models once per seed on the same dataset (the dataset
seed is ``--seed``) and reports the mean and std over seeds. Each model is also tested on the
natural-rate test set (``goalrl.experiments.natural_rate``), beside its majority baseline, and each
3D group shows the front-view ceiling of its test split (``goalrl.experiments.front_view``).
``--curve 50,150`` also trains RGB models (first seed) on fewer training scenes per group, to show
what more synthetic data buys (plot in results/stability_generalization_curve.png). Writes
results/stability_generalization.json and .md with the paper's accuracies beside ours.

    python recipes/stability_generalization.py --scale smoke|default|paper [--train-seeds 0,1,2]
        [--curve N,N] [--natural-data DIR | --no-natural]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from goalrl.core import paper
from goalrl.core.figures import pyplot, save_png
from goalrl.core.results import Row
from goalrl.experiments.front_view import ceiling_percent
from goalrl.experiments.natural_rate import natural_cells
from goalrl.experiments.recipe_args import RecipeArgs, parse_recipe
from goalrl.experiments.stability import (
    Scale,
    Spec,
    fingerprints,
    percent,
    prepare,
    stability_parser,
    train_cap,
    train_many,
)
from goalrl.towers.sampling import SCENE_GROUPS

NAME = "stability_generalization"


def main(argv: list[str] | None = None) -> int:
    args, curve, seeds = _parse(argv)
    setup = prepare(args, natural=True)
    args, scale = setup.args, setup.scale
    per_seed: list[dict] = []
    smaller: list[dict] = []
    models: dict[str, dict] = {}
    for seed in seeds:
        specs = [Spec(_run("rgb", seed, seeds), None, None, scale.epochs),
                 Spec(_run("mask", seed, seeds), None, None, scale.epochs, True)]
        if seed == seeds[0]:
            specs += [Spec(f"rgb-n{n}", None, None, scale.epochs, train_per_group=train_cap(args, n))
                      for n in curve]
        # the recipe's options with ``seed`` as the training seed (the dataset is already chosen)
        reports = train_many(args.replace(seed=seed), setup.data, NAME, specs)
        rgb, mask, *more = reports
        if args.fingerprint:
            models.update(fingerprints([s.run_name for s in specs], reports))
        nat = {kind: setup.evaluate_natural(NAME, spec.run_name, None)
               for kind, spec in zip(("rgb", "mask"), specs, strict=False)}
        per_seed.append({"seed": seed, "rgb": rgb, "mask": mask, "natural": nat})
        smaller = smaller or more
    groups = [g for g in SCENE_GROUPS if g in per_seed[0]["rgb"]["accuracy_per_group"]]
    ceilings = setup.ceilings(groups)
    rows = [_row(g, per_seed, ceilings) for g in groups]
    rows.append(_mean_row(rows, per_seed))
    first = per_seed[0]["rgb"]
    points = {scale.per_group // 2: first, **dict(zip(curve, smaller, strict=True))}
    if curve:
        _plot_curve(points, args.results / f"{NAME}_curve.png")
    for row in rows:
        print(f"{row.label:<14} RGB {row.ours['RGB']:5.1f}  mask {row.ours['mask']:5.1f}  "
              f"paper {row.paper['RGB']}")
    setup.write(
        NAME, rows, title="Generalization: one model for all 16 groups, test accuracy (%) per group",
        notes=_notes(scale, seeds, setup.natural), curve=curve, train_seeds=seeds,
        extra={"seeds": [_seed_extra(s) for s in per_seed], "front_view": ceilings,
               "curve": {str(n): {"accuracy": r["accuracy"],
                                  "accuracy_per_group": r["accuracy_per_group"]}
                         for n, r in sorted(points.items())},
               **({"fingerprint": models} if args.fingerprint else {})},
    )
    return 0


def _run(kind: str, seed: int, seeds: list[int]) -> str:
    """Run name of one model: ``rgb`` / ``mask`` for the first seed, ``rgb-s1`` ... for others."""
    return kind if seed == seeds[0] else f"{kind}-s{seed}"


def _seed_extra(result: dict) -> dict:
    return {"seed": result["seed"],
            **{kind: {"accuracy_per_group": result[kind]["accuracy_per_group"],
                      "train_time_s": result[kind]["train_time_s"],
                      "history": result[kind]["history"],
                      "natural": None if result["natural"][kind] is None
                      else result["natural"][kind]["accuracy_per_group"]}
               for kind in ("rgb", "mask")}}


def _parse(argv: list[str] | None) -> tuple[RecipeArgs, list[int], list[int]]:
    """The options, the curve's train scenes per group and the
    training seeds."""
    p = stability_parser(__doc__.splitlines()[0], natural=True)
    p.add_argument("--curve", default="",
                   help="comma-separated smaller train scenes per group (an accuracy-vs-data curve)")
    p.add_argument("--train-seeds", default=None, metavar="S,S",
                   help="training seeds, comma-separated (default: --seed alone); the dataset "
                        "is always --seed's")
    args = parse_recipe(p, argv)
    seeds = _ints(args.train_seeds) if args.train_seeds else [args.seed]
    if len(set(seeds)) != len(seeds):
        p.error(f"--train-seeds repeats a seed: {args.train_seeds}")
    return args, _ints(args.curve), seeds


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


def _row(group: str, per_seed: list[dict], ceilings: dict) -> Row:
    rgb = [percent(s["rgb"]["accuracy_per_group"][group]) for s in per_seed]
    mask = [percent(s["mask"]["accuracy_per_group"][group]) for s in per_seed]
    natural = [natural_cells(s["natural"]["rgb"], group) for s in per_seed]
    nat = [c["natural"] for c in natural]
    ours = {
        "RGB": _mean(rgb),
        "mask": _mean(mask),
        "majority": percent(per_seed[0]["rgb"]["majority_baseline_per_group"][group]),
        "natural": None if None in nat else _mean(nat),
        "natural majority": natural[0]["natural majority"],
        "front-view ceiling": ceiling_percent(ceilings, group),
    }
    return Row(group, ours, {"RGB": paper.stability_value(paper.GENERALIZATION, group)},
               _spreads(rgb, mask, nat))


def _mean(values: list) -> float:
    return round(sum(values) / len(values), 1)


def _spreads(rgb: list, mask: list, natural: list) -> dict[str, float]:
    """Std over training seeds (none with one seed)."""
    if len(rgb) < 2:
        return {}
    spread = {"RGB": float(np.std(rgb)), "mask": float(np.std(mask))}
    if None not in natural:
        spread["natural"] = float(np.std(natural))
    return {k: round(v, 1) for k, v in spread.items()}


def _mean_row(rows: list[Row], per_seed: list[dict]) -> Row:
    """Mean over groups (of each seed's model, then over seeds for the spread)."""
    def mean_of(metric: str) -> float | None:
        values = [r.ours[metric] for r in rows]
        return None if None in values else _mean(values)

    ours = {m: mean_of(m) for m in ("RGB", "mask", "majority", "natural", "natural majority")}
    ours["front-view ceiling"] = None
    per = {kind: [_mean([percent(s[kind]["accuracy_per_group"][r.label]) for r in rows])
                  for s in per_seed] for kind in ("rgb", "mask")}
    nat = [None if s["natural"]["rgb"] is None else
           _mean([natural_cells(s["natural"]["rgb"], r.label)["natural"] for r in rows])
           for s in per_seed]
    paper: dict[str, float | None] = {"RGB": _mean([r.paper["RGB"] for r in rows])}
    return Row("mean of groups", ours, paper, _spreads(per["rgb"], per["mask"], nat))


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


def _notes(scale: Scale, seeds: list[int], natural: Path | None) -> str:
    spread = (f"Each cell is the mean ± std (population) over training seeds "
              f"{', '.join(map(str, seeds))} on one dataset; " if len(seeds) > 1
              else f"One training seed ({seeds[0]}); ")
    nat = ("'natural' = the RGB models on a natural-rate test set (another seed of the same "
           "generator and camera, every tower kept whatever its label, so the labels come at the "
           "generator's own rate, unlike the balanced test split); 'natural majority' = always "
           "guessing that set's more common label. " if natural is not None
           else "No natural-rate test set (--no-natural). ")
    return (
        spread + f"trained from scratch ({scale.image_size} px input, {scale.epochs} epochs) on "
        f"{scale.per_group // 2} train scenes per group x 16 groups; tested on the other "
        f"{scale.per_group - scale.per_group // 2} per group (balanced). The paper: VGG fine-tuned "
        "from ImageNet on 800 px renders, 500 train scenes per group. 'mask' = the same network on "
        "foreground masks (1 channel); the paper gives no per-group table for masks. 'majority' = "
        "always guessing the group's more common label. " + nat + "'front-view ceiling' (3D "
        "groups) = 100 % minus the share of test scenes that fall only in depth (they stand when "
        "pybullet locks the blocks to the image plane). It is no bound on a reader of the front "
        "image: the camera shows some depth (it looks down at 12 degrees), and a model can beat "
        "it (goalrl.experiments.front_view)."
    )


if __name__ == "__main__":
    sys.exit(main())
