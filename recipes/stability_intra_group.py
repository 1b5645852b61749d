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

from goalrl.core import paper
from goalrl.core.results import Row
from goalrl.experiments.front_view import ceiling_percent
from goalrl.experiments.natural_rate import natural_cells
from goalrl.experiments.recipe_args import parse_recipe
from goalrl.experiments.stability import (
    INTRA_GROUPS,
    Scale,
    Spec,
    fingerprints,
    percent,
    prepare,
    slim,
    stability_parser,
    train_many,
)

NAME = "stability_intra_group"


def main(argv: list[str] | None = None) -> int:
    parser = stability_parser(__doc__.splitlines()[0], natural=True)
    setup = prepare(parse_recipe(parser, argv), natural=True)
    args, scale = setup.args, setup.scale
    specs = [Spec(group, [group], [group], scale.intra_epochs) for group in INTRA_GROUPS]
    reports = dict(zip(INTRA_GROUPS, train_many(args, setup.data, NAME, specs), strict=True))
    ceilings = setup.ceilings(INTRA_GROUPS)
    rows, naturals = [], {}
    for group, report in reports.items():
        naturals[group] = setup.evaluate_natural(NAME, group, [group])
        ours = {
            "accuracy": percent(report["accuracy"]),
            "majority": percent(report["majority_baseline_per_group"][group]),
            **natural_cells(naturals[group], group),
            "front-view ceiling": ceiling_percent(ceilings, group),
        }
        cited = paper.stability_value(paper.INTRA, group)
        rows.append(Row(group, ours, {"accuracy": cited}))
        print(f"{group}: {ours['accuracy']:.1f}% (paper {cited})")
    setup.write(
        NAME, rows, title="Intra-group stability prediction: accuracy (%) per scene group",
        notes=_notes(scale),
        extra={"reports": {g: _slim(r) for g, r in reports.items()}, "front_view": ceilings,
               "natural": {g: None if r is None else _slim(r) for g, r in naturals.items()},
               **_fingerprint(args.fingerprint, reports, naturals)},
    )
    return 0


def _notes(scale: Scale) -> str:
    return (
        f"One {scale.image_size} px model per group, trained from scratch on "
        f"{scale.per_group // 2} scenes/group for {scale.intra_epochs} epochs and tested on the "
        f"other {scale.per_group - scale.per_group // 2}. The paper fine-tuned an ImageNet VGG on "
        "800 px renders of 500 scenes/group. 'majority' = always guessing the group's more common "
        "label on the test split (balanced). 'natural' = the same model on its group of the "
        "natural-rate test set (another seed, every tower kept whatever its label), beside that "
        "set's majority baseline ('natural majority'). 'front-view ceiling' (3D groups) = 100 % "
        "minus the share of test scenes that fall only in depth (they stand when pybullet locks "
        "the blocks to the image plane). It is no bound on a reader of the front image: the "
        "camera shows some depth (it looks down at 12 degrees), and a model can beat it "
        "(goalrl.experiments.front_view)."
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
    return slim(report, "stable_fraction_per_group")


if __name__ == "__main__":
    sys.exit(main())
