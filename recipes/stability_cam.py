"""CAM vs optical flow (paper, "Discussion"): does the unstable-class CAM find the weak spot?

For the unstable test scenes, the class activation map of the "unstable" class is compared with the
optical-flow magnitude of the collapse (OpenCV DIS between the frame before and after simulation):
Pearson correlation and the overlap (IoU) of the top-20% regions, against chance baselines (a CAM
of another scene, a centre prior) and the tower's own silhouette. The model is the generalization
recipe's RGB run of the same scale when it exists (else one is trained here). Writes
results/stability_cam.json, .md and a figure original | CAM | flow (results/stability_cam.png).

    python recipes/stability_cam.py --scale smoke|default|paper [--run RUN] [--limit N]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from goalrl.core.results import Row
from goalrl.experiments.recipe_args import RecipeArgs, parse_recipe
from goalrl.experiments.stability import (
    Setup,
    model_fingerprint,
    prepare,
    run_folder,
    stability_parser,
    train_eval,
)
from goalrl.vision.cam import save_cam_figure
from goalrl.vision.cam_flow import CamFlowResult, analyze
from goalrl.vision.predict import CHECKPOINT_NAME, load_model

NAME = "stability_cam"
FINGERPRINT_LIMIT = 16  # unstable test scenes at most under --fingerprint (one per group)
LABELS = {
    "cam": "CAM (unstable) vs flow",
    "shuffled": "chance: another scene's CAM",
    "centre": "chance: centre prior",
    "mask": "silhouette: blurred foreground mask",
}


def main(argv: list[str] | None = None) -> int:
    args, run, limit = _parse(argv)
    setup = prepare(args)
    args, data = setup.args, setup.data
    run = run or _model_run(setup)
    limit = min(limit or FINGERPRINT_LIMIT, FINGERPRINT_LIMIT) if args.fingerprint else limit
    result = analyze(load_model(run), data, np.random.default_rng(args.seed),
                     analysis_size=min(setup.scale.render_size, 128), limit=limit,
                     progress=args.progress)
    summary = result.summary()
    rows = [_row(LABELS[name], summary[name]) for name in LABELS]
    figure = args.results / f"{NAME}.png"
    _figure(result, figure, np.random.default_rng(args.seed))
    extra = _extra(result, run, figure)
    if args.fingerprint:  # a replay's folders are its own: the paths relative to them
        extra.update(run=str(run.relative_to(args.runs)), figure=figure.name)
        extra["fingerprint"] = {"rgb": model_fingerprint(run, data, None),
                                "cam_p_stable": dict(zip(result.ids, result.p_stable.tolist(),
                                                         strict=True))}
    for row in rows:
        print(f"{row.label:<38} pearson {row.ours['pearson']:.3f}  top-20% IoU {row.ours['top-20% IoU']:.3f}")
    setup.write(NAME, rows, title="CAM of the unstable class vs optical flow of the collapse",
                notes=_notes(extra), extra=extra, run=str(run), limit=limit)
    return 0


def _parse(argv: list[str] | None) -> tuple[RecipeArgs, Path | None, int | None]:
    """The options, ``--run`` (never under ``--fingerprint``) and
    ``--limit``."""
    p = stability_parser(__doc__.splitlines()[0])
    p.add_argument("--run", type=Path, default=None,
                   help="a trained RGB model run (default: the generalization recipe's, else new)")
    p.add_argument("--limit", type=int, default=None, help="at most N unstable test scenes")
    args = parse_recipe(p, argv)
    return args, None if args.fingerprint else args.run, args.limit


def _model_run(setup: Setup) -> Path:
    """The generalization recipe's RGB run of this scale, or a new one trained here (always
    under ``--fingerprint``)."""
    args = setup.args
    shared = run_folder(args, "stability_generalization", "rgb")
    if (shared / CHECKPOINT_NAME).is_file() and not args.fingerprint:
        return shared
    train_eval(args, setup.data, "rgb", NAME, None, None, setup.scale.epochs)
    return run_folder(args, NAME, "rgb")


def _row(label: str, s: dict[str, float]) -> Row:
    return Row(label, {"pearson": s["pearson_mean"], "top-20% IoU": s["top_iou_mean"]}, {},
               {"pearson": s["pearson_sem"], "top-20% IoU": s["top_iou_sem"]})


def _extra(result: CamFlowResult, run: Path, figure: Path) -> dict:
    cam = np.array([s["pearson"] for s in result.scores["cam"]])
    shuffled = np.array([s["pearson"] for s in result.scores["shuffled"]])
    mask = np.array([s["pearson"] for s in result.scores["mask"]])
    per_group = {g: float(cam[np.asarray(result.groups) == g].mean()) for g in dict.fromkeys(result.groups)}
    return {
        "n_unstable_test_scenes": len(result.ids),
        "fraction_cam_beats_shuffled": float((cam > shuffled).mean()),
        "fraction_cam_beats_mask": float((cam > mask).mean()),
        "fraction_cam_pearson_above_0.3": float((cam > 0.3).mean()),
        "fraction_predicted_unstable": float((result.p_stable < 0.5).mean()),
        "cam_pearson_per_group": per_group,
        "summary": result.summary(), "run": str(run), "figure": str(figure),
        "per_image": {i: {k: result.scores[k][j] for k in result.scores} for j, i in enumerate(result.ids)},
    }


def _figure(result: CamFlowResult, path: Path, rng: np.random.Generator) -> None:
    """Four best-agreeing scenes, then two picked at random (labelled with their scores)."""
    pearson = np.array([s["pearson"] for s in result.scores["cam"]])
    best = list(np.argsort(-pearson)[:4])
    rest = [i for i in range(len(pearson)) if i not in best]
    picks = best + list(rng.choice(rest, size=min(2, len(rest)), replace=False))
    ex = [result.examples[i] for i in picks]
    titles = [f"{'best' if k < len(best) else 'random'}: {result.groups[i]}\nr={pearson[i]:.2f}"
              for k, i in enumerate(picks)]
    save_cam_figure([e["before"] for e in ex], [e["cam"] for e in ex], [e["flow"] for e in ex],
                    path, titles)


def _notes(extra: dict) -> str:
    return (
        f"{extra['n_unstable_test_scenes']} unstable test scenes. Values are means ± standard "
        "error over scenes. The CAM's Pearson correlation with the flow beats a CAM of another "
        f"scene on {100 * extra['fraction_cam_beats_shuffled']:.0f}% of scenes and the tower's "
        f"blurred silhouette on {100 * extra['fraction_cam_beats_mask']:.0f}%. A random map's top-20% "
        "IoU is 0.111. The paper shows this qualitatively only (no number to compare with)."
    )


if __name__ == "__main__":
    sys.exit(main())
