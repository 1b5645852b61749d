"""Intra-group experiment (paper, "Prediction Performance"): train and test within each scene group.

One model per group of the paper's table (Uni 2D, Uni 3D, NonUni 2D for 4/6/10/14 blocks), trained
on the group's train split and tested on its test split. Writes results/stability_intra_group.json
and .md with the paper's accuracies beside ours and the majority-class baseline.

    python recipes/stability_intra_group.py --scale smoke|default|paper
"""

from __future__ import annotations

import sys
import time

from goalrl.core.results import Row, write_results
from goalrl.experiments.stability_recipes import (
    BLOCKS,
    PAPER_INTRA,
    Spec,
    ensure_data,
    paper_value,
    parse_args,
    percent,
    recipe_config,
    scale_of,
    train_many,
)

NAME = "stability_intra_group"
GROUPS = [f"{n}B-{variant}" for variant in PAPER_INTRA for n in BLOCKS]


def main(argv: list[str] | None = None) -> int:
    args = parse_args(__doc__.splitlines()[0], argv)
    scale = scale_of(args)
    start = time.perf_counter()
    data = ensure_data(args, scale)
    specs = [Spec(group, [group], [group], scale.intra_epochs) for group in GROUPS]
    reports = dict(zip(GROUPS, train_many(args, data, NAME, specs), strict=True))
    rows = []
    for group, report in reports.items():
        ours = {
            "accuracy": percent(report["accuracy"]),
            "majority": percent(report["majority_baseline_per_group"][group]),
        }
        rows.append(Row(group, ours, {"accuracy": paper_value(PAPER_INTRA, group)}))
        print(f"{group}: {ours['accuracy']:.1f}% (paper {paper_value(PAPER_INTRA, group)})")
    write_results(
        NAME, rows, title="Intra-group stability prediction: accuracy (%) per scene group",
        config=recipe_config(args, scale, data), wall_time_s=time.perf_counter() - start,
        notes=_notes(scale), out_dir=args.results,
        extra={"reports": {g: _slim(r) for g, r in reports.items()}},
    )
    return 0


def _notes(scale) -> str:
    return (
        f"One {scale.image_size} px model per group, trained from scratch on "
        f"{scale.per_group // 2} scenes/group for {scale.intra_epochs} epochs and tested on the "
        f"other {scale.per_group - scale.per_group // 2}. The paper fine-tuned an ImageNet VGG on "
        "800 px renders of 500 scenes/group. 'majority' = always guessing the group's more common "
        "label on the test split."
    )


def _slim(report: dict) -> dict:
    keep = ("accuracy", "n", "stable_fraction_per_group", "train_time_s", "history")
    return {k: report[k] for k in keep if k in report}


if __name__ == "__main__":
    sys.exit(main())
