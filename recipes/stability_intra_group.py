"""Intra-group experiment (paper, "Prediction Performance"): train and test within each scene group.

One model per group of the paper's table (Uni 2D, Uni 3D, NonUni 2D for 4/6/10/14 blocks), trained
on the group's train split and tested on its test split. Writes results/stability_intra_group.json
and .md with the paper's accuracies beside ours and the majority-class baseline, each model's
accuracy on its group of the natural-rate test set (``goalrl.experiments.natural_rate``) beside
that set's majority baseline, and the front-view ceiling of each 3D group
(``goalrl.experiments.front_view``).

    python recipes/stability_intra_group.py --scale smoke|default|paper [--natural-data DIR | --no-natural]
"""

from __future__ import annotations

import sys
import time

from goalrl.core.results import Row, write_results
from goalrl.experiments.front_view import ceiling_percent, front_view_ceilings
from goalrl.experiments.natural_rate import (
    add_natural_flags,
    ensure_natural_data,
    evaluate_natural,
    natural_cells,
)
from goalrl.experiments.stability_recipes import (
    BLOCKS,
    PAPER_INTRA,
    Spec,
    ensure_data,
    fingerprint_args,
    fingerprints,
    paper_value,
    percent,
    recipe_config,
    run_folder,
    scale_of,
    stability_parser,
    train_many,
)

NAME = "stability_intra_group"
GROUPS = [f"{n}B-{variant}" for variant in PAPER_INTRA for n in BLOCKS]


def main(argv: list[str] | None = None) -> int:
    parser = stability_parser(__doc__.splitlines()[0])
    add_natural_flags(parser)
    args = fingerprint_args(parser.parse_args(argv))
    scale = scale_of(args)
    start = time.perf_counter()
    data = ensure_data(args, scale)
    natural = ensure_natural_data(args, scale.render_size)
    specs = [Spec(group, [group], [group], scale.intra_epochs) for group in GROUPS]
    reports = dict(zip(GROUPS, train_many(args, data, NAME, specs), strict=True))
    ceilings = front_view_ceilings(data, GROUPS, args.runs, workers=args.workers,
                                   executor=args.executor, reuse=not args.fingerprint)
    rows, naturals = [], {}
    for group, report in reports.items():
        naturals[group] = evaluate_natural(run_folder(args, NAME, group), natural, [group])
        ours = {
            "accuracy": percent(report["accuracy"]),
            "majority": percent(report["majority_baseline_per_group"][group]),
            **natural_cells(naturals[group], group),
            "front-view ceiling": ceiling_percent(ceilings, group),
        }
        rows.append(Row(group, ours, {"accuracy": paper_value(PAPER_INTRA, group)}))
        print(f"{group}: {ours['accuracy']:.1f}% (paper {paper_value(PAPER_INTRA, group)})")
    write_results(
        NAME, rows, title="Intra-group stability prediction: accuracy (%) per scene group",
        config={**recipe_config(args, scale, data),
                "natural_data": None if natural is None else str(natural)},
        wall_time_s=time.perf_counter() - start, notes=_notes(scale), out_dir=args.results,
        extra={"reports": {g: _slim(r) for g, r in reports.items()}, "front_view": ceilings,
               "natural": {g: None if r is None else _slim(r) for g, r in naturals.items()},
               **_fingerprint(args.fingerprint, reports, naturals)},
    )
    return 0


def _notes(scale) -> str:
    return (
        f"One {scale.image_size} px model per group, trained from scratch on "
        f"{scale.per_group // 2} scenes/group for {scale.intra_epochs} epochs and tested on the "
        f"other {scale.per_group - scale.per_group // 2}. The paper fine-tuned an ImageNet VGG on "
        "800 px renders of 500 scenes/group. 'majority' = always guessing the group's more common "
        "label on the test split (balanced). 'natural' = the same model on its group of the "
        "natural-rate test set (another seed, every tower kept whatever its label), beside that "
        "set's majority baseline ('natural majority'). 'front-view ceiling' (3D groups) = 100 % "
        "minus the share of test scenes that fall only in depth (they stand when pybullet locks "
        "the blocks to the image plane): the best a reader of the front image can do if it reads "
        "everything else right."
    )


def _fingerprint(on: bool, reports: dict, naturals: dict) -> dict:
    """``--fingerprint``: each model's parameter hash and test P(stable), and its natural-set
    accuracies per group."""
    if not on:
        return {}
    natural = {g: None if r is None else r["accuracy_per_group"] for g, r in naturals.items()}
    return {"fingerprint": fingerprints(list(reports), list(reports.values())),
            "natural_accuracy": natural}


def _slim(report: dict) -> dict:
    keep = ("accuracy", "n", "stable_fraction_per_group", "train_time_s", "history")
    return {k: report[k] for k in keep if k in report}


if __name__ == "__main__":
    sys.exit(main())
