"""Single-block stacking (paper, "Prediction on Real World Data" and "Manipulation Test").

Six single-layer test structures are built in pybullet and photographed with a look unlike the
training renders (painted blocks, jittered 4:3 camera, lighting change, noise) plus the empty
scene; background subtraction gives the foreground mask, the top-most horizontal surface gives 9
horizontal and 5 vertical candidate placements, and the mask-trained stability classifier scores
each candidate's mask. Ground truth: pybullet (2 s, tau). Baxter (simulated) places every
candidate predicted stable, up to 3 attempts. Baselines: the analytic oracle (grid backend) and
placing at the structure's centre of mass. The model is a mask classifier trained here on the
placement groups ``{3..7}B-2D-Place`` (a standing single-layer structure plus one lying or
standing block; ``goalrl.towers.placement_groups``), generated once into
``<data-root>/placement-<scale>-n<N>-s<seed>`` (N: smoke 4, default 400, paper 1000 per group;
``--per-group`` overrides). Writes results/single_block_stacking.json,
.md, one figure per scene (candidates coloured by prediction and by ground truth) and a rerun
recording of Baxter placing (results/single_block_stacking.rrd).

    python recipes/single_block_stacking.py --scale smoke|default|paper [--run RUN]
        [--scenes 0,1,..] [--max-placements N] [--no-robot]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from goalrl.core.figures import pyplot, save_png
from goalrl.core.results import Row, write_results
from goalrl.experiments.stability_recipes import (
    recipe_config,
    run_folder,
    scale_of,
    stability_parser,
    train_eval,
)
from goalrl.placement import scenes as sb
from goalrl.placement.candidates import CONFIGURATIONS
from goalrl.placement.evaluation import SceneOutcome, evaluate_scene, summarize
from goalrl.robot.recording import record_robot
from goalrl.towers.layout import index_path
from goalrl.towers.placement_groups import PLACEMENT_GROUPS
from goalrl.towers.writer import GenerateConfig, generate
from goalrl.vision.predict import predict_images

NAME = "single_block_stacking"
SHORT = {"horizontal": "H", "vertical": "V"}
# Paper, Table "Results for real world test": per scene (H, V) prediction accuracy (%) and
# manipulation success (%) with (successful / all ground-truth-stable placements).
PAPER_PRED = ((66.7, 100.0), (66.7, 60.0), (88.9, 100.0), (77.8, 80.0), (100.0, 40.0), (66.7, 60.0))
PAPER_MANI = ((80.0, 100.0), (66.7, 100.0), (66.7, 100.0), (66.7, 66.7), (100.0, 25.0), (0.0, 0.0))
PAPER_OVERALL_PRED = 78.6
PLACEMENT_PER_GROUP = {"smoke": 4, "default": 400, "paper": 1000}  # training scenes per group
SMOKE_SCENES = "0"
SMOKE_PLACEMENTS = 1


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    scale = scale_of(args)
    start = time.perf_counter()
    run = args.run or _model_run(args, scale.epochs)
    streams = np.random.default_rng(args.seed).spawn(len(sb.STRUCTURES))  # one per scene
    scenes = _scene_list(args.scenes or (SMOKE_SCENES if args.scale == "smoke" else None))
    max_place = args.max_placements or (SMOKE_PLACEMENTS if args.scale == "smoke" else None)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in scenes:
            rng = streams[i]
            scene = sb.render_test_scene(i, rng)
            out = evaluate_scene(scene, lambda ps: predict_images(run, ps, masks=True),
                                 Path(tmp) / f"scene{i}", None if args.no_robot else rng,
                                 max_placements=max_place, frame_every=1)
            results.append(out)
            _figure(scene, out, args.results / f"{NAME}_scene{i}.png")
            print(f"scene {i}: {summarize(out)}")
    rows = [row for out in results for row in _rows(out)] + [_overall(results)]
    recording = _record(results, args.results / f"{NAME}.rrd")
    write_results(
        NAME, rows, title="Single-block stacking: prediction accuracy and manipulation success (%)",
        config={**_config(args, scale), "run": str(run), "scenes": scenes,
                "max_placements": max_place, "robot": not args.no_robot},
        wall_time_s=time.perf_counter() - start, notes=_notes(max_place, args.no_robot),
        out_dir=args.results,
        extra={"per_scene": {o.index: summarize(o) for o in results}, "recording": recording},
    )
    return 0


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = stability_parser(__doc__.splitlines()[0])
    p.add_argument("--run", type=Path, default=None, help="a mask-trained model run")
    p.add_argument("--scenes", default=None, help="comma-separated scene indices 0-5")
    p.add_argument("--max-placements", type=int, default=None, help="per scene")
    p.add_argument("--no-robot", action="store_true", help="prediction only, no Baxter")
    return p.parse_args(argv)


def _scene_list(text: str | None) -> list[int]:
    return list(range(len(sb.STRUCTURES))) if text is None else [int(t) for t in text.split(",")]


def _model_run(args: argparse.Namespace, epochs: int) -> Path:
    """A mask classifier trained here on the placement groups (structure + one placed block).

    The tower groups hold one block per level and never a standing block, unlike the test
    queries; see ``goalrl.towers.placement_groups``. Finished runs are reused with ``--reuse``.
    """
    data = _placement_data(args)
    if not index_path(data).is_file():
        # the fit camera: candidate masks are cropped to its framing (placement.candidates);
        # placement groups are drawn by their own sampler, so the column name keeps old bytes
        config = GenerateConfig(groups=PLACEMENT_GROUPS, per_group=_per_group(args),
                                image_size=scale_of(args).render_size, seed=args.seed,
                                generator="column", camera="fit", settle=False)
        generate(data, config, workers=args.workers, executor=args.executor,
                 progress=not args.no_progress)
    train_eval(args, data, "mask", NAME, None, None, epochs, masks=True)
    return run_folder(args, NAME, "mask")


def _per_group(args: argparse.Namespace) -> int:
    return args.per_group or PLACEMENT_PER_GROUP[args.scale]


def _placement_data(args: argparse.Namespace) -> Path:
    """The placement dataset: ``--data`` or ``<data-root>/placement-<scale>-n<N>-s<seed>``."""
    return args.data or args.data_root / f"placement-{args.scale}-n{_per_group(args)}-s{args.seed}"


def _config(args: argparse.Namespace, scale) -> dict:
    data = _placement_data(args)
    base = recipe_config(args, scale, data) if index_path(data).is_file() else {
        "scale": args.scale, "seed": args.seed, "model": args.model}
    return {**base, "per_group": _per_group(args), "train_per_group": _per_group(args) // 2}


def _rows(out: SceneOutcome) -> list[Row]:
    s = summarize(out)
    rows = []
    for k, config in enumerate(CONFIGURATIONS):
        c = s[config]
        mani = c["manipulation_success"]
        ours = {"prediction": round(100 * float(c["prediction_accuracy"] or 0), 1),
                "manipulation": None if mani is None else round(100 * float(mani), 1),
                "oracle": round(100 * float(c["oracle_accuracy"] or 0), 1),
                "CoM stable": c["com_baseline_stable"]}
        paper = {"prediction": PAPER_PRED[out.index][k], "manipulation": PAPER_MANI[out.index][k]}
        label = f"scene {out.index + 1} {SHORT[config]} ({c['successful_placements']}/{c['ground_truth_stable']})"
        rows.append(Row(label, ours, paper))
    return rows


def _overall(results: list[SceneOutcome]) -> Row:
    outcomes = [o for r in results for o in r.outcomes]
    pred = 100 * float(np.mean([o.predicted == o.truth for o in outcomes]))
    oracle = 100 * float(np.mean([o.oracle == o.truth for o in outcomes]))
    stable = sum(o.truth for o in outcomes)
    placing = all(r.placing for r in results)
    mani = 100 * sum(bool(o.placed) for o in outcomes) / stable if placing and stable else None
    ours = {"prediction": round(pred, 1), "oracle": round(oracle, 1),
            "manipulation": None if mani is None else round(mani, 1)}
    return Row("all candidates", ours, {"prediction": PAPER_OVERALL_PRED})


def _figure(scene: sb.TestScene, out: SceneOutcome, path: Path) -> None:
    """Test photo | candidates by prediction | by ground truth (green stable, red unstable)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    axes[0].imshow(scene.image)
    axes[0].set_title(f"scene {out.index + 1}")
    for ax, title, key in ((axes[1], "predicted", "predicted"), (axes[2], "ground truth", "truth")):
        ax.imshow(scene.image)
        for o in out.outcomes:
            c = o.candidate
            ok = getattr(o, key)
            ax.add_patch(plt.Rectangle((c.x0, c.y0), c.x1 - c.x0, c.y1 - c.y0, fill=False,
                                       edgecolor="tab:green" if ok else "tab:red", lw=0.8))
        ax.set_title(title)
    for ax in axes:
        ax.axis("off")
    save_png(fig, path, dpi=100, bbox_inches="tight")


def _record(results: list[SceneOutcome], path: Path) -> dict[str, int]:
    runs = [o.logs for r in results for o in r.outcomes if o.logs]
    halves = [np.array([*[np.array(b.size) / 2 for b in sb.build_structure(r.index).blocks],
                        np.array(o.block.size) / 2])
              for r in results for o in r.outcomes if o.logs]
    if not runs:
        return {"runs": 0, "steps": 0, "frames": 0}
    return record_robot(path, runs, halves, title="Baxter places the predicted-stable candidates")


def _notes(max_place: int | None, no_robot: bool) -> str:
    robot = ("Baxter was not run (--no-robot): manipulation is empty." if no_robot else
             f"Baxter placed at most {max_place} predicted-stable candidates per scene, so "
             "manipulation success is a lower bound." if max_place else
             "Baxter placed every predicted-stable candidate (up to 3 attempts, 2 mm noise).")
    return ("Scenes are simulated (pybullet) with a changed look, not the paper's photographs. "
            "Our scene i is our own single-layer structure, not the paper's real scene i: the "
            "paper columns are printed beside ours row by row only as the paper's own per-scene "
            "figures (its Table of six real scenes), so compare the 'all candidates' row, not "
            "single rows. The towers are the column generator's, with the fitted camera, as "
            "before issue 16. "
            "Labels: (successful / ground-truth-stable placements). 'oracle' = analytic grid "
            "backend's accuracy against pybullet; 'CoM stable' = 1 when the candidate nearest the "
            f"structure's centre of mass is stable. {robot}")


if __name__ == "__main__":
    sys.exit(main())
