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
import time

from goalrl.core.results import Row, write_results
from goalrl.experiments.natural_rate import (
    add_natural_flags,
    ensure_natural_data,
    evaluate_natural,
    natural_cells,
)
from goalrl.experiments.stability_recipes import (
    COMPLEX,
    PAPER_CROSS,
    SIMPLE,
    Spec,
    ensure_data,
    fingerprint_args,
    fingerprints,
    percent,
    recipe_config,
    run_folder,
    scale_of,
    stability_parser,
    train_many,
)
from goalrl.vision.predict import evaluate_run

NAME = "stability_cross_group"
DIRECTIONS = {"simple -> complex": (SIMPLE, COMPLEX), "complex -> simple": (COMPLEX, SIMPLE)}


def main(argv: list[str] | None = None) -> int:
    parser = stability_parser(__doc__.splitlines()[0])
    add_natural_flags(parser)
    args = fingerprint_args(parser.parse_args(argv))
    scale = scale_of(args)
    start = time.perf_counter()
    data = ensure_data(args, scale)
    natural = ensure_natural_data(args, scale.render_size)
    specs = [Spec(label.replace(" -> ", "-to-"), train, test, scale.epochs)
             for label, (train, test) in DIRECTIONS.items()]
    reports = train_many(args, data, NAME, specs)
    rows, extra = [], {}
    for spec, label, report in zip(specs, DIRECTIONS, reports, strict=True):
        train_groups, test_groups = spec.train_groups, spec.test_groups
        run = run_folder(args, NAME, spec.run_name)
        # Also the same model on its own groups' test split (how much is lost in transfer).
        own = evaluate_run(run, data, train_groups, progress=False)
        evaluate_run(run, data, test_groups, progress=False)  # leave eval.json = the transfer test
        nat = evaluate_natural(run, natural, test_groups)
        ours = {
            "accuracy": percent(report["accuracy"]),
            "same-groups accuracy": percent(own["accuracy"]),
            "majority": percent(_majority(report)),
            **natural_cells(nat),
        }
        rows.append(Row(label, ours, {"accuracy": PAPER_CROSS[label]}))
        extra[label] = {"transfer": report["accuracy_per_group"], "same": own["accuracy_per_group"],
                        "natural": None if nat is None else nat["accuracy_per_group"],
                        "train_time_s": report["train_time_s"], "history": report["history"]}
        print(f"{label}: {ours['accuracy']:.1f}% (paper {PAPER_CROSS[label]})")
    if args.fingerprint:
        extra["fingerprint"] = fingerprints([s.run_name for s in specs], reports)
    write_results(
        NAME, rows, title="Cross-group stability prediction: accuracy (%)",
        config={**recipe_config(args, scale, data),
                "natural_data": None if natural is None else str(natural)},
        wall_time_s=time.perf_counter() - start,
        notes=_notes(scale), out_dir=args.results, extra=extra,
    )
    return 0


def _majority(report: dict) -> float:
    """Accuracy of always guessing the test set's more common label."""
    fracs, counts = report["stable_fraction_per_group"], report["n_per_group"]
    stable = sum(fracs[g] * counts[g] for g in fracs) / sum(counts.values())
    return max(stable, 1.0 - stable)


def _notes(scale) -> str:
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
