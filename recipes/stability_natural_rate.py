"""Natural-rate stability accuracy with the prior the generator implies (ours; the paper's sets
were not balanced).

The models of the generalization and intra-group recipes are trained on balanced data, so their
P(stable) carries a 50 % prior. On a natural-rate test set (``goalrl.experiments.natural_rate``) a
group whose towers mostly stand (4B: 91-94 % stable) then loses to guessing "stable". Bayes' rule
moves the prior without retraining: with the group's natural stable rate pi, the posterior is
``pi p / (pi p + (1 - pi)(1 - p))``, so predict stable when ``p >= 1 - pi``. pi comes from the
training dataset itself (``summary.json``: stable towers among all towers sampled while balancing
it), never from the test labels. This recipe trains nothing: it reads the finished runs (the
generalization recipe's ``rgb`` runs of every training seed found, and the intra-group runs) and
writes results/stability_natural_rate.json / .md: per group the accuracy at the 0.5 threshold and
at the prior-corrected one, beside the natural-rate majority baseline and the paper's number.

    python recipes/stability_natural_rate.py --scale smoke|default|paper [--natural-data DIR]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from goalrl.core import paper
from goalrl.core.results import Row
from goalrl.experiments.recipe_args import RecipeArgs, parse_recipe
from goalrl.experiments.stability import (
    INTRA_GROUPS,
    Setup,
    Spec,
    fingerprints,
    percent,
    prepare,
    run_folder,
    stability_parser,
    train_many,
)
from goalrl.towers.layout import SUMMARY_NAME
from goalrl.towers.sampling import SCENE_GROUPS

NAME = "stability_natural_rate"
GENERAL = "stability_generalization"
INTRA = "stability_intra_group"
# --fingerprint trains the runs the recorded tables read: the generalization recipe's RGB runs of
# training seeds 0, 1, 2 (rgb, rgb-s1, rgb-s2) and the intra-group runs
FINGERPRINT_SEEDS = (0, 1, 2)


def main(argv: list[str] | None = None) -> int:
    parser = stability_parser(__doc__.splitlines()[0], natural=True)
    args = parse_recipe(parser, argv)
    if args.no_natural:
        parser.error("this recipe is the natural-rate test; drop --no-natural")
    setup = prepare(args, natural=True)
    args, natural = setup.args, setup.natural
    assert natural is not None
    priors = natural_priors(setup.data)
    models = _train_runs(setup) if args.fingerprint else {}
    general = [r for r in _general_runs(args) if (r / "model.pt").is_file()]
    if not general:
        parser.error(f"no finished generalization run under {run_folder(args, GENERAL, 'rgb')}; "
                     f"run recipes/{GENERAL}.py --scale {args.scale} first")
    scored = {run: group_scores(run, natural, None) for run in general}
    rows = [_row(g, scored, priors, _intra(args, natural, g)) for g in SCENE_GROUPS if g in priors]
    for row in rows:
        print(f"{row.label:<14} 0.5: {row.ours['natural']:5.1f}  prior: "
              f"{row.ours['natural, prior-corrected']:5.1f}  majority "
              f"{row.ours['natural majority']:5.1f}  paper {row.paper['natural']}")
    rows.append(_mean_row(rows))
    setup.write(
        NAME, rows, title="Natural-rate test sets: stability accuracy (%) at the 0.5 threshold and "
        "with the generator's prior", notes=_notes(len(general)),
        extra=_fingerprint(args, models, scored, natural) if args.fingerprint else None,
        runs=[str(r) for r in general], priors=priors)
    return 0


def _train_runs(setup: Setup) -> dict[str, dict]:
    """``--fingerprint``: the runs this recipe reads, trained here at the tiny budget (the
    generalization RGB runs of ``FINGERPRINT_SEEDS``, the intra-group runs); their
    ``model_fingerprint`` by ``<recipe>/<run>``."""
    args, data, scale = setup.args, setup.data, setup.scale
    models = {}
    for seed in FINGERPRINT_SEEDS:
        name = "rgb" if seed == FINGERPRINT_SEEDS[0] else f"rgb-s{seed}"
        report = train_many(args.replace(seed=seed), data, GENERAL,
                            [Spec(name, None, None, scale.epochs)])
        models.update(fingerprints([f"{GENERAL}/{name}"], report))
    specs = [Spec(g, [g], [g], scale.intra_epochs) for g in INTRA_GROUPS]
    models.update(fingerprints([f"{INTRA}/{s.run_name}" for s in specs],
                               train_many(args, data, INTRA, specs)))
    return models


def _fingerprint(args: RecipeArgs, models: dict, scored: dict, natural: Path) -> dict:
    """The trained models' fingerprints and every model's P(stable) of each natural-set scene,
    by group (the generalization runs, then the intra-group runs on their own group)."""
    p_stable = {f"{GENERAL}/{run.name}": {g: s[0].tolist() for g, s in by_group.items()}
                for run, by_group in scored.items()}
    for group in INTRA_GROUPS:
        intra = _intra(args, natural, group)
        p_stable[f"{INTRA}/{group}"] = {group: None if intra is None else intra[0].tolist()}
    return {"fingerprint": models, "natural_p_stable": p_stable}


def natural_priors(data: Path) -> dict[str, float]:
    """Per group, the natural stable rate the dataset's own generation measured."""
    summary = json.loads((Path(data) / SUMMARY_NAME).read_text())
    return {g: float(s["natural_stable_rate"]) for g, s in summary["groups"].items()
            if s.get("natural_stable_rate") is not None}


def group_scores(run: Path, natural: Path, groups: list[str] | None) -> dict[str, tuple]:
    """Per group of the natural set: (P(stable) of RUN's model, labels), both splits."""
    from goalrl.vision.data import load_split
    from goalrl.vision.predict import load_model, predict_proba

    loaded = load_model(run)
    out: dict[str, tuple] = {}
    for split in ("train", "test"):
        part = load_split(natural, split, groups, loaded.image_size, loaded.masks, progress=False)
        probs, labels = predict_proba(loaded.model, part.images), part.labels.numpy()
        names = np.asarray(part.groups)
        for g in dict.fromkeys(part.groups):
            sel = names == g
            p0, y0 = out.get(g, (np.zeros(0), np.zeros(0, dtype=np.int64)))
            out[g] = (np.concatenate([p0, probs[sel]]), np.concatenate([y0, labels[sel]]))
    return out


def accuracies(probs: np.ndarray, labels: np.ndarray, prior: float) -> tuple[float, float]:
    """Accuracy at 0.5 and at the prior-corrected threshold ``1 - prior``."""
    return (float(np.mean((probs >= 0.5) == labels)),
            float(np.mean((probs >= 1.0 - prior) == labels)))


def _general_runs(args: RecipeArgs) -> list[Path]:
    base = run_folder(args, GENERAL, "rgb")
    return [base, *sorted(base.parent.glob("rgb-s*"))]


def _intra(args: RecipeArgs, natural: Path, group: str) -> tuple | None:
    run = run_folder(args, INTRA, group)
    if not (run / "model.pt").is_file():
        return None
    return group_scores(run, natural, [group])[group]


def _row(group: str, scored: dict, priors: dict[str, float], intra: tuple | None) -> Row:
    prior = priors[group]
    pairs = [accuracies(*s[group], prior) for s in scored.values()]
    labels = next(iter(scored.values()))[group][1]
    stable = float(np.mean(labels))
    ours = {"natural": _mean(p[0] for p in pairs), "natural, prior-corrected": _mean(p[1] for p in pairs),
            "natural majority": percent(max(stable, 1 - stable)), "prior (train data)": percent(prior),
            "intra-group, prior-corrected": None if intra is None else
            percent(accuracies(*intra, prior)[1])}
    spread = ({"natural": _std(p[0] for p in pairs), "natural, prior-corrected": _std(p[1] for p in pairs)}
              if len(pairs) > 1 else {})
    cited = {"natural": paper.stability_value(paper.GENERALIZATION, group),
             "intra-group, prior-corrected": paper.stability_value(paper.INTRA, group)}
    return Row(group, ours, cited, spread)


def _mean_row(rows: list[Row]) -> Row:
    keys = ("natural", "natural, prior-corrected", "natural majority")
    ours = {k: round(sum(r.ours[k] for r in rows) / len(rows), 1) for k in keys}  # type: ignore[misc]
    cited = {"natural": round(sum(r.paper["natural"] for r in rows) / len(rows), 1)}  # type: ignore[misc]
    return Row("mean of groups", ours, cited)


def _mean(values) -> float:
    return round(100.0 * float(np.mean(list(values))), 1)


def _std(values) -> float:
    return round(100.0 * float(np.std(list(values))), 1)


def _notes(n_runs: int) -> str:
    return (f"Models: the generalization recipe's RGB runs ({n_runs} training seed(s): mean ± std "
            "over them) and, in the intra-group column, each group's own intra-group model (one "
            "seed; the paper's intra-group number beside it). Test set: every scene of the "
            "natural-rate set (another seed of the same generator and camera, the first tower "
            "drawn kept whatever its label); 'natural majority' = always guessing its more common "
            "label. 'prior-corrected': predict stable when P(stable) >= 1 - pi, with pi the "
            "group's natural stable rate measured while generating the training data (its "
            "summary.json; no test label is used). The paper's numbers are from its own test "
            "sets, whose balance it does not state; we read them as natural-rate sets, "
            "since the issue says they were not balanced.")


if __name__ == "__main__":
    sys.exit(main())
