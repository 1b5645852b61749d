"""Single-block stacking (paper, "Prediction on Real World Data" and "Manipulation Test").

Six single-layer test structures are built in pybullet and photographed with a look unlike the
training renders (painted blocks, jittered 4:3 camera, lighting change, noise) plus the empty
scene; background subtraction gives the foreground mask, the top-most horizontal surface gives 9
horizontal and 5 vertical candidate placements, and a mask-trained stability classifier scores
each candidate's mask. Ground truth: pybullet (2 s, tau). Baxter (simulated) places every
candidate predicted stable, up to 3 attempts, and (ours) every ground-truth-stable one the
classifier turned down, so the robot's own success rate is measured too. Baselines: the analytic
oracle (grid backend) and placing at the structure's centre of mass.

One camera scale (issue 16): the training scenes are rendered by the fixed camera (the same
pixels per metre in every group) at ``RENDER_SIZE`` px, and every mask the classifier sees, in
training and at test time, goes through ``goalrl.placement.windows.metric_window``: 8 px per
block side in a 16 m, 128 px window. Two mask classifiers are trained and compared on the same
candidates (``--train-on`` picks the one Baxter follows):

- ``towers``: the dropper's single-layer tower groups ``{4,6}B-2D-{Uni,NonUni}``, the stability
  data itself (Tetris-like: blocks side by side, upright blocks), so the test queries are in its
  training distribution;
- ``placement``: the placement groups ``{3..7}B-2D-Place`` (a standing structure plus one lying or
  standing block; ``goalrl.towers.placement_groups``), drawn like the test queries.

Data go to ``<data-root>/single-block-<source>-<scale>-n<N>-s<seed>`` (N: smoke 4, default 400,
paper 1000 per group; ``--per-group`` overrides) and their windowed masks to ``...-window``.
Writes results/single_block_stacking.json, .md, one figure per scene (candidates coloured by
prediction and by ground truth) and a rerun recording of Baxter placing
(results/single_block_stacking.rrd).

    python recipes/single_block_stacking.py --scale smoke|default|paper [--train-on towers|placement]
        [--run RUN] [--scenes 0,1,..] [--max-placements N] [--no-robot]
"""

from __future__ import annotations

import hashlib
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from goalrl.core import paper
from goalrl.core.figures import pyplot, save_png
from goalrl.core.results import Row, write_results
from goalrl.experiments.recipe_args import RecipeArgs, parse_recipe
from goalrl.experiments.stability import (
    FitCell,
    fingerprint_args,
    fit_cells,
    model_fingerprint,
    run_folder,
    scale_of,
    scenes_found,
    stability_parser,
)
from goalrl.placement import scenes as sb
from goalrl.placement.candidates import CONFIGURATIONS
from goalrl.placement.evaluation import (
    CandidateOutcome,
    SceneOutcome,
    evaluate_scene,
    metrics,
    summarize,
)
from goalrl.placement.windows import SIDE, window_dataset
from goalrl.robot.recording import record_robot
from goalrl.towers.layout import index_path
from goalrl.towers.placement_groups import PLACEMENT_GROUPS
from goalrl.towers.writer import GenerateConfig, generate
from goalrl.vision.predict import predict_images

NAME = "single_block_stacking"
SHORT = {"horizontal": "H", "vertical": "V"}
PER_GROUP = {"smoke": 4, "default": 400, "paper": 1000}  # training scenes per group (half train)
RENDER_SIZE = 448  # px: fixed camera, 11.8 px/m; the window (8 px/m) is cut from it
# the training sources: single-layer dropper towers of 4 and 6 blocks, or the placement groups
SOURCES = {"towers": ("4B-2D-Uni", "4B-2D-NonUni", "6B-2D-Uni", "6B-2D-NonUni"),
           "placement": PLACEMENT_GROUPS}
SMOKE_SCENES = "0"
SMOKE_PLACEMENTS = 1
# --fingerprint (goalrl.core.fingerprint; fresh data and runs: stability.fingerprint_args,
# its epochs: scale_of): both classifiers trained on 3 scenes per group, not the kit's 4: the
# fewest with a train split (scene 0 or 2, both stable; the unstable 1 is test), as unstable
# placement scenes are rare (seconds of sampling each); scene 0 scored; Baxter makes 1 placement
# (a predicted-stable candidate, else, when the recorded run placed them too, a
# ground-truth-stable one): it loads Baxter and runs 2 s of physics
FINGERPRINT_PER_GROUP, FINGERPRINT_SCENES, FINGERPRINT_PLACEMENTS = 3, "0", 1


def main(argv: list[str] | None = None) -> int:
    args, stable_cut = _fingerprint_cut(_parse(argv))
    start = time.perf_counter()
    runs = {args.train_on: args.run} if args.run else _model_runs(args)
    other = {name: run for name, run in runs.items() if name != args.train_on}
    streams = np.random.default_rng(args.seed).spawn(len(sb.STRUCTURES))  # one per scene
    scenes = _scene_list(args.scenes or (SMOKE_SCENES if args.scale == "smoke" else None))
    max_place = args.max_placements or (SMOKE_PLACEMENTS if args.scale == "smoke" else None)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in scenes:
            rng = streams[i]
            scene = sb.render_test_scene(i, rng)
            out = evaluate_scene(scene, _scorer(runs[args.train_on]), Path(tmp) / f"scene{i}",
                                 None if args.no_robot else rng, max_placements=max_place,
                                 frame_every=1, others={n: _scorer(r) for n, r in other.items()},
                                 place_stable=not max_place if stable_cut is None else stable_cut,
                                 max_total=None if stable_cut is None else FINGERPRINT_PLACEMENTS)
            results.append(out)
            _figure(scene, out, args.results / f"{NAME}_scene{i}.png")
            print(f"scene {i}: {summarize(out)}")
    rows = [row for out in results for row in _rows(out)] + [_overall(results)]
    recording = _record(results, args.results / f"{NAME}.rrd")
    behaviour = _fingerprint_extra(args, runs, results) if args.fingerprint else {}
    write_results(
        NAME, rows, title="Single-block stacking: prediction accuracy and manipulation success (%)",
        config={**_config(args), "runs": {n: str(r) for n, r in runs.items()}, "scenes": scenes,
                "max_placements": max_place, "robot": not args.no_robot, **args.marks()},
        wall_time_s=time.perf_counter() - start, notes=_notes(args, max_place),
        out_dir=args.results,
        extra={"per_scene": {o.index: summarize(o) for o in results}, "recording": recording,
               **behaviour},
    )
    return 0


def _parse(argv: list[str] | None) -> RecipeArgs:
    p = stability_parser(__doc__.splitlines()[0])
    p.add_argument("--train-on", choices=sorted(SOURCES), default="towers",
                   help="the classifier Baxter follows (the other is scored beside it)")
    p.add_argument("--run", type=Path, default=None,
                   help="a mask-trained model run (windowed masks) to use instead of training")
    p.add_argument("--scenes", default=None, help="comma-separated scene indices 0-5")
    p.add_argument("--max-placements", type=int, default=None, help="per scene")
    p.add_argument("--no-robot", action="store_true", help="prediction only, no Baxter")
    return fingerprint_args(parse_recipe(p, argv))


def _fingerprint_cut(args: RecipeArgs) -> tuple[RecipeArgs, bool | None]:
    """Under ``--fingerprint``: ``args`` cut to the fingerprint's budget (``FINGERPRINT_*``;
    ``--run`` ignored: both classifiers are trained here) and whether the recorded command placed
    the ground-truth-stable candidates too (no placement cap); else ``args`` and None."""
    if not args.fingerprint:
        return args, None
    smoke = args.scale == "smoke"
    place_stable = not (args.max_placements or (SMOKE_PLACEMENTS if smoke else None))
    return args.replace(run=None, per_group=FINGERPRINT_PER_GROUP,
                        scenes=args.scenes or (SMOKE_SCENES if smoke else FINGERPRINT_SCENES),
                        max_placements=FINGERPRINT_PLACEMENTS), place_stable


def _fingerprint_extra(args: RecipeArgs, runs: dict[str, Path],
                       results: list[SceneOutcome]) -> dict[str, Any]:
    """The fingerprint's sensitive outputs: each classifier's ``model_fingerprint`` (parameter
    sha256, P(stable) of its test scenes) and, per scene, every candidate's probabilities, truths
    and Baxter's result (a sha256 of the poses and joints it logged)."""

    def candidate(o: CandidateOutcome) -> dict[str, Any]:
        logs = [b"".join(a.tobytes() for a in (log.ee, log.centers, log.quaternions,
                                               np.array(list(log.joints.values()))))
                for log in o.logs]
        return {"p_stable": o.p_stable, "others": o.others, "truth": o.truth, "oracle": o.oracle,
                "placed": o.placed, "attempts": o.attempts, "logs_sha256": _sha(logs)}

    return {"classifiers": {name: model_fingerprint(run, _window_data(args, name), None)
                            for name, run in runs.items()},
            "candidates": {r.index: [candidate(o) for o in r.outcomes] for r in results}}


def _sha(chunks: Any) -> str:
    h = hashlib.sha256()
    for chunk in chunks:
        h.update(chunk)
    return h.hexdigest()


def _scene_list(text: str | None) -> list[int]:
    return list(range(len(sb.STRUCTURES))) if text is None else [int(t) for t in text.split(",")]


def _scorer(run: Path):
    return lambda paths: predict_images(run, paths, masks=True)


def _model_runs(args: RecipeArgs) -> dict[str, Path]:
    """One mask classifier per training source, on its windowed masks (reused with ``--reuse``)."""
    from goalrl.vision.config import TrainConfig

    scale = scale_of(args)
    cells = []
    for source in SOURCES:
        data = window_dataset(_source_data(args, source), _window_data(args, source),
                              progress=args.progress)
        cells.append(FitCell(TrainConfig(
            data=str(data), out=str(run_folder(args, NAME, source)), model=args.model,
            epochs=scale.epochs, image_size=SIDE, masks=True, seed=args.seed,
            threads=args.threads, eval_every=max(1, scale.epochs // 6),
            progress=args.progress and args.workers <= 1,
            extra={"recipe": NAME, "scale": args.scale, "source": source}), args.reuse))
    fit_cells(args, cells)
    return {source: run_folder(args, NAME, source) for source in SOURCES}


def _source_data(args: RecipeArgs, source: str) -> Path:
    """Generate (once) the fixed-camera training scenes of ``source``; return the folder."""
    data = _data_dir(args, source)
    if not index_path(data).is_file():
        config = GenerateConfig(groups=SOURCES[source], per_group=_per_group(args),
                                image_size=RENDER_SIZE, seed=args.seed, camera="fixed")
        generate(data, config, workers=args.workers, executor=args.executor,
                 progress=args.progress)
    return data


def _per_group(args: RecipeArgs) -> int:
    return args.per_group or PER_GROUP[args.scale]


def _data_dir(args: RecipeArgs, source: str) -> Path:
    return args.data_root / f"single-block-{source}-{args.scale}-n{_per_group(args)}-s{args.seed}"


def _window_data(args: RecipeArgs, source: str) -> Path:
    return _data_dir(args, source).with_name(_data_dir(args, source).name + "-window")


def _config(args: RecipeArgs) -> dict:
    from goalrl.placement.windows import PX_PER_M

    scale = scale_of(args)
    found = {source: scenes_found(_window_data(args, source)) for source in SOURCES}
    return {"scale": args.scale, "seed": args.seed, "model": args.model, "train_on": args.train_on,
            "sources": {s: list(g) for s, g in SOURCES.items()}, "scenes_found": found,
            "data": {s: str(_window_data(args, s)) for s in SOURCES},
            "per_group": _per_group(args), "train_per_group": _per_group(args) // 2,
            "render_size": RENDER_SIZE, "camera": "fixed", "window_px_per_m": PX_PER_M,
            "image_size": SIDE, "epochs": scale.epochs, "threads": args.threads}


def _pct(x: Any) -> float | None:
    return None if x is None else round(100 * float(x), 1)


def _rows(out: SceneOutcome) -> list[Row]:
    rows = []
    for k, config in enumerate(CONFIGURATIONS):
        outcomes = [o for o in out.outcomes if o.candidate.configuration == config]
        cited: dict[str, float | None] = {
            "prediction": paper.SINGLE_BLOCK_PREDICTION[out.index][k],
            "manipulation": paper.SINGLE_BLOCK_MANIPULATION[out.index][k]}
        m = metrics(outcomes, out.placing)
        ours = {**_percent(m), "CoM stable": int(outcomes[out.com_choice[config]].truth)}
        rows.append(Row(f"scene {out.index + 1} {SHORT[config]} {_count(m)}", ours, cited))
    return rows


def _overall(results: list[SceneOutcome]) -> Row:
    m = metrics([o for r in results for o in r.outcomes], all(r.placing for r in results))
    cited: dict[str, float | None] = {"prediction": paper.SINGLE_BLOCK_OVERALL_PREDICTION}
    return Row(f"all candidates {_count(m)}", _percent(m), cited)


def _percent(m: dict[str, Any]) -> dict[str, float | None]:
    """The table's columns (%) from ``placement.evaluation.metrics``: the followed classifier,
    each compared one (``<name>-trained``), Baxter on the ground-truth-stable ones, the oracle."""
    out = {"prediction": _pct(m["prediction_accuracy"]),
           "manipulation": _pct(m["manipulation_success"])}
    for key in m:
        if key.startswith("prediction_accuracy_"):
            name = key[len("prediction_accuracy_"):]
            out[f"prediction, {name}-trained"] = _pct(m[key])
            out[f"manipulation, {name}-trained"] = _pct(m[f"manipulation_success_{name}"])
    tried = m["stable_tried"]
    out["Baxter on stable"] = _pct(m["stable_placed"] / tried) if tried else None
    out["oracle"] = _pct(m["oracle_accuracy"])
    return out


def _count(m: dict[str, Any]) -> str:
    """'(successful / ground-truth-stable placements)', or '(n stable)' without Baxter."""
    if m["successful_placements"] is None:
        return f"({m['ground_truth_stable']} stable)"
    return f"({m['successful_placements']}/{m['ground_truth_stable']})"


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


def _notes(args: RecipeArgs, max_place: int | None) -> str:
    if args.no_robot:
        robot = "Baxter was not run (--no-robot): manipulation is empty."
    elif max_place:
        robot = (f"Baxter placed at most {max_place} predicted-stable candidates per scene, so "
                 "manipulation success is a lower bound.")
    else:
        robot = ("Baxter placed every predicted-stable candidate (up to 3 attempts, 2 mm noise) "
                 "and, for 'Baxter on stable' (ours), every ground-truth-stable one predicted "
                 "unstable too.")
    other = ", ".join(f"'prediction, {n}-trained'" for n in SOURCES if n != args.train_on)
    return ("Scenes are simulated (pybullet) with a changed look, not the paper's photographs. "
            "Our scene i is our own single-layer structure, not the paper's real scene i: the "
            "paper columns are printed beside ours row by row only as the paper's own per-scene "
            "figures (its Table of six real scenes), so compare the 'all candidates' row, not "
            "single rows. "
            f"'prediction' = the mask classifier trained on the {args.train_on} source "
            f"({', '.join(SOURCES[args.train_on])}), which Baxter follows; {other} = the classifier "
            "trained on the other source, on the same candidates. Both are trained from scratch "
            "on fixed-camera renders, every mask (training scenes and test candidates) brought "
            "to one scale, 8 px per block side in a 16 m, 128 px window "
            "(goalrl.placement.windows). "
            "Labels: (successful / ground-truth-stable placements). 'manipulation' = the paper's "
            "metric, successful placements of predicted-stable candidates / ground-truth-stable "
            "candidates; 'Baxter on stable' (ours) = the share of ground-truth-stable candidates "
            "Baxter placed without a fall; 'oracle' = analytic grid backend's accuracy against "
            "pybullet; 'CoM stable' = 1 when the candidate nearest the structure's centre of mass "
            f"is stable. {robot}")


if __name__ == "__main__":
    sys.exit(main())
