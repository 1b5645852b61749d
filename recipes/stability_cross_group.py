"""Cross-group experiment (paper, "Prediction Performance"): simple (4, 6 blocks) <-> complex (10, 14).

Two models: trained on every simple group's train split and tested on every complex group's test
split, and the reverse. Writes results/stability_cross_group.json and .md with the paper's 69.9%
and 86.9% beside ours, plus the in-distribution accuracy and majority baseline of each direction,
and the transfer accuracy on the natural-rate test set of the target groups
(``goalrl.experiments.natural_rate``) beside that set's majority baseline.

    python recipes/stability_cross_group.py --scale smoke|default|paper [--natural-data DIR | --no-natural]
"""

from __future__ import annotations

import sys

from goalrl.core import paper
from goalrl.core.results import Row
from goalrl.experiments.natural_rate import natural_cells, pooled_majority
from goalrl.experiments.recipe_args import parse_recipe
from goalrl.experiments.stability import (
    COMPLEX,
    SIMPLE,
    Scale,
    Spec,
    fingerprint_extra,
    percent,
    prepare,
    run_folder,
    stability_parser,
    train_many,
)
from goalrl.vision.predict import evaluate_run

NAME = "stability_cross_group"
DIRECTIONS = {"simple -> complex": (SIMPLE, COMPLEX), "complex -> simple": (COMPLEX, SIMPLE)}


def main(argv: list[str] | None = None) -> int:
    parser = stability_parser(__doc__.splitlines()[0], natural=True)
    setup = prepare(parse_recipe(parser, argv), natural=True)
    args, data = setup.args, setup.data
    specs = [Spec(label.replace(" -> ", "-to-"), train, test, setup.scale.epochs)
             for label, (train, test) in DIRECTIONS.items()]
    reports = train_many(args, data, NAME, specs)
    rows, extra = [], {}
    for spec, label, report in zip(specs, DIRECTIONS, reports, strict=True):
        run = run_folder(args, NAME, spec.run_name)
        # Also the same model on its own groups' test split (how much is lost in transfer).
        own = evaluate_run(run, data, spec.train_groups, progress=False)
        evaluate_run(run, data, spec.test_groups, progress=False)  # leave eval.json = the transfer test
        nat = setup.evaluate_natural(NAME, spec.run_name, spec.test_groups)
        ours = {
            "accuracy": percent(report["accuracy"]),
            "same-groups accuracy": percent(own["accuracy"]),
            "majority": percent(pooled_majority(report)),
            **natural_cells(nat),
        }
        rows.append(Row(label, ours, {"accuracy": paper.CROSS[label]}))
        extra[label] = {"transfer": report["accuracy_per_group"], "same": own["accuracy_per_group"],
                        "natural": None if nat is None else nat["accuracy_per_group"],
                        "train_time_s": report["train_time_s"], "history": report["history"]}
        print(f"{label}: {ours['accuracy']:.1f}% (paper {paper.CROSS[label]})")
    extra.update(fingerprint_extra(args, [s.run_name for s in specs], reports))
    setup.write(NAME, rows, title="Cross-group stability prediction: accuracy (%)",
                notes=_notes(setup.scale), extra=extra)
    return 0


def _notes(scale: Scale) -> str:
    return (
        f"Simple = the 8 groups with 4 or 6 blocks, complex = the 8 with 10 or 14 (2D/3D, "
        f"Uni/NonUni). {scale.per_group // 2} train scenes per group, {scale.image_size} px, "
        f"{scale.epochs} epochs, trained from scratch. 'same-groups accuracy' = the model on the "
        "test split of the groups it was trained on. 'natural' = the transfer test on the target "
        "groups of the natural-rate test set (another seed, every tower kept whatever its "
        "label), beside that set's majority baseline ('natural majority')."
    )


if __name__ == "__main__":
    sys.exit(main())
