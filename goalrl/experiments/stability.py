"""The stability recipes' kit: scales, the shared datasets, train + evaluate, the results file.

All stability recipes of one scale share one dataset with all 16 scene groups,
``<data-root>/stability-<scale>-<generator>-n<N>-s<seed>`` (``dataset_folder``; generated once
through the one writer, ``goalrl.towers.writer``, then reused), so the intra-group, cross-group,
generalization and CAM recipes see the same fixed 50/50 split, as in the paper. The writer grows
every group evenly, so a stopped run can be made usable with ``--rebuild-index``. A dataset of one
generator is never reused for a run of another (folders made before the generator was in the
name, ``stability-<scale>-n<N>-s<seed>``, hold column towers). ``--generator NAME`` picks the
towers (``goalrl.towers.sampling.GENERATORS``; default the ``DEFAULT_GENERATOR``). The views and
resolution recipes draw their groups alone (``ensure_group_data``) and again from other cameras
(``draw_view``); the per-group recipes also test on a natural-rate set (``ensure_natural_data``,
``goalrl.experiments.natural_rate``).

A recipe parses with ``stability_parser`` and ``parse_recipe``; ``prepare`` gives its ``Setup``
(the options cut by ``fingerprint_args``, the scale, the datasets, the start time), whose ``write``
writes the results file with ``recipe_config``. Runs go to
``<runs>/<recipe>-<scale>/<run name>`` (``run_folder``); each model is a cell of
``goalrl.experiments.cells`` (``train_many``; ``--workers`` processes or ``--executor ray`` tasks).

``--fingerprint`` (``goalrl.core.fingerprint``): the scale's cells (groups, variants, seeds, render
and input sizes) at a tiny budget (``fingerprint_scale``: ``FINGERPRINT_PER_GROUP`` scenes per
group, ``FINGERPRINT_EPOCHS`` epochs, ``FINGERPRINT_SIMULATION``), on datasets and runs generated
afresh under ``<data-root>/fingerprint`` and ``<runs>/fingerprint`` (``fingerprint_args``:
``--data``, ``--natural-data`` and ``--reuse`` are ignored); each model's parameter hash and
per-scene P(stable) go into the results (``model_fingerprint``, ``fingerprint_extra``).

The dataset alone, from the command line::

    python -m goalrl.experiments.stability OUT --per-group N --image-size PX --seed S --workers W
        [--executor local|ray] [--rebuild-index]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from goalrl.core.flags import RegistryChoice
from goalrl.core.paper import INTRA, STABILITY_BLOCKS, stability_value
from goalrl.core.parallel import EXECUTORS
from goalrl.core.provenance import note_code, same_code
from goalrl.core.results import Row, write_results
from goalrl.experiments.cells import run_cells
from goalrl.experiments.front_view import ceiling_percent, front_view_ceilings
from goalrl.experiments.natural_rate import (
    SEED_OFFSET,
    camera_suffix,
    evaluate_natural,
    natural_folder,
    natural_per_group,
)
from goalrl.experiments.parser import recipe_parser
from goalrl.experiments.recipe_args import RecipeArgs
from goalrl.towers.jobs import CAMERAS, DEFAULT_CAMERA
from goalrl.towers.sampling import DEFAULT_GENERATOR, GENERATORS, SCENE_GROUPS


@dataclass(frozen=True)
class Scale:
    """How big a recipe run is.

    per_group: scenes per scene group (half train, half test); render_size: rendered image side
    (px); image_size: network input side (px); epochs: training epochs per model;
    intra_epochs: epochs for the small single-group runs of the intra-group recipe.
    """

    per_group: int
    render_size: int
    image_size: int
    epochs: int
    intra_epochs: int


SCALES = {
    "smoke": Scale(per_group=4, render_size=32, image_size=32, epochs=1, intra_epochs=1),
    "default": Scale(per_group=300, render_size=128, image_size=64, epochs=12, intra_epochs=20),
    "paper": Scale(per_group=1000, render_size=128, image_size=64, epochs=15, intra_epochs=30),
}

# --fingerprint: 4 scenes per group give each split one stable and one unstable scene
FINGERPRINT_PER_GROUP = 4
FINGERPRINT_EPOCHS = 1
FINGERPRINT_TRAIN_CAP = 1  # train scenes per group of a smaller-data cell (a curve point)
FINGERPRINT_FOLDER = "fingerprint"  # under --data-root and --runs: a replay's own, made afresh
# Under ``--fingerprint`` a scene is simulated this long at this rate (the recorded datasets: 2 s at
# 1000 Hz): the same code path at an eighth of the physics steps, so a replay fits its budget.
FINGERPRINT_SIMULATION = {"seconds": 1.0, "hz": 250}

SIMPLE = [g for g in SCENE_GROUPS if g.split("B-")[0] in ("4", "6")]
COMPLEX = [g for g in SCENE_GROUPS if g.split("B-")[0] in ("10", "14")]
INTRA_GROUPS = [f"{n}B-{variant}" for variant in INTRA for n in STABILITY_BLOCKS]  # the intra table's


# --- options -----------------------------------------------------------------------------------


def stability_parser(description: str, natural: bool = False) -> argparse.ArgumentParser:
    """The recipe parser with the stability flags and ``--generator`` (``natural``: also
    ``--natural-data DIR`` and ``--no-natural``); a recipe adds its own flags, then parses with
    ``parse_recipe`` and starts with ``prepare``."""
    p = recipe_parser(description, scales=tuple(SCALES), seeds=False, stability=True)
    p.add_argument("--generator", type=RegistryChoice("generator", GENERATORS.names),
                   default=DEFAULT_GENERATOR, metavar="|".join(GENERATORS.names()),
                   help="tower generator of the generated datasets")
    p.add_argument("--camera", type=RegistryChoice("camera", CAMERAS.names), default=DEFAULT_CAMERA,
                   metavar="|".join(CAMERAS.names()),
                   help="camera of the generated datasets (group: one scale per scene group, the "
                        "towers filling the image; fixed: one scale for every group, as the "
                        "results made before)")
    if natural:
        p.add_argument("--natural-data", type=Path, default=None, metavar="DIR",
                       help="natural-rate test set to use as it is (default: generated beside "
                            "--data-root)")
        p.add_argument("--no-natural", action="store_true",
                       help="skip the natural-rate test set (its columns show '-')")
    return p


def fingerprint_args(args: RecipeArgs) -> RecipeArgs:
    """The options as given; under ``--fingerprint`` a copy that reads and writes only a replay's
    own folders, emptied first (``<data-root>/fingerprint``, ``<runs>/fingerprint``), with
    ``--data``, ``--natural-data`` and ``--reuse`` dropped: nothing finished is reused."""
    if not args.fingerprint:
        return args
    return args.replace(data=None, reuse=False, natural_data=None,
                        data_root=_fresh(args.data_root), runs=_fresh(args.runs))


def _fresh(root: Path) -> Path:
    folder = Path(root) / FINGERPRINT_FOLDER
    shutil.rmtree(folder, ignore_errors=True)
    return folder


def scale_of(args: RecipeArgs) -> Scale:
    """The chosen scale with command-line overrides applied (``--fingerprint``: its tiny cut)."""
    s = SCALES[args.scale]
    if args.fingerprint:
        return fingerprint_scale(s)
    return Scale(
        per_group=args.per_group or s.per_group,
        render_size=s.render_size,
        image_size=s.image_size,
        epochs=args.epochs or s.epochs,
        intra_epochs=args.epochs or s.intra_epochs,
    )


def fingerprint_scale(scale: Scale) -> Scale:
    """``scale`` cut for ``--fingerprint``: its render and input sizes, ``FINGERPRINT_PER_GROUP``
    scenes per group and ``FINGERPRINT_EPOCHS`` epochs."""
    return Scale(per_group=FINGERPRINT_PER_GROUP, render_size=scale.render_size,
                 image_size=scale.image_size, epochs=FINGERPRINT_EPOCHS,
                 intra_epochs=FINGERPRINT_EPOCHS)


def train_cap(args: RecipeArgs, n: int) -> int:
    """Train scenes per group of a smaller-data cell: ``n``, at most ``FINGERPRINT_TRAIN_CAP``
    under ``--fingerprint``."""
    return min(n, FINGERPRINT_TRAIN_CAP) if args.fingerprint else n


def generator_suffix(args: RecipeArgs) -> str:
    """``-<generator>`` for a dataset folder name of a ``--generator`` other than the default
    (the default's names stay as they were)."""
    return "" if args.generator == DEFAULT_GENERATOR else f"-{args.generator}"


# --- datasets ----------------------------------------------------------------------------------


def simulation(fingerprint: bool) -> dict[str, Any]:
    """The ``GenerateConfig`` simulation overrides: none, or ``FINGERPRINT_SIMULATION``."""
    return dict(FINGERPRINT_SIMULATION) if fingerprint else {}


def dataset_folder(
    data_root: Path, scale: str, per_group: int, seed: int, generator: str = DEFAULT_GENERATOR,
    camera: str = "fixed",
) -> Path:
    """Where the recipes keep the dataset of ``scale``, ``per_group`` scenes, ``seed``,
    ``generator`` and ``camera`` (``camera_suffix``)."""
    name = f"stability-{scale}-{generator}-n{per_group}-s{seed}"
    return Path(data_root) / f"{name}{camera_suffix(camera)}"


def generate_dataset(
    root: Path, per_group: int, image_size: int, seed: int, workers: int,
    groups: tuple[str, ...] = SCENE_GROUPS, progress: bool = True, executor: str = "local",
    generator: str = DEFAULT_GENERATOR, fingerprint: bool = False, natural_rate: bool = False,
    camera: str = DEFAULT_CAMERA,
) -> None:
    """Generate (or resume) ``groups`` x ``per_group`` scenes at ``image_size`` px of ``generator``
    towers into ``root`` with ``workers`` processes (``executor="ray"``: Ray tasks);
    ``fingerprint``: at the ``FINGERPRINT_SIMULATION`` length and rate; ``natural_rate``: every
    first tower drawn kept (``GenerateConfig.natural_rate``); ``camera``: ``towers.jobs.CAMERAS``."""
    from goalrl.towers.writer import GenerateConfig, generate

    config = GenerateConfig(groups=groups, per_group=per_group, image_size=image_size, seed=seed,
                            generator=generator, natural_rate=natural_rate, camera=camera,
                            **simulation(fingerprint))
    generate(root, config, workers=workers, executor=executor, progress=progress)


def ensure_data(args: RecipeArgs, scale: Scale) -> Path:
    """Generate (or reuse) the shared 16-group dataset of this scale and ``--generator``; return
    its folder.

    ``--data DIR`` skips generation and uses DIR as it is (e.g. a partly generated folder whose
    index was rebuilt); the recipes report the per-group counts they actually found.
    """
    from goalrl.towers.layout import index_path

    if args.data is not None:
        return Path(args.data)
    out = dataset_folder(args.data_root, args.scale, scale.per_group, args.seed, args.generator,
                         args.camera)
    index = index_path(out)
    if index.is_file() and _count_lines(index) >= scale.per_group * len(SCENE_GROUPS):
        return out
    _generate(args, out, scale, SCENE_GROUPS)
    return out


def _generate(args: RecipeArgs, out: Path, scale: Scale, groups: tuple[str, ...]) -> None:
    generate_dataset(out, scale.per_group, scale.render_size, args.seed, args.workers,
                     groups=groups, executor=args.executor, progress=args.progress,
                     generator=args.generator, fingerprint=args.fingerprint, camera=args.camera)


def _count_lines(path: Path) -> int:
    with path.open() as fh:
        return sum(1 for line in fh if line.strip())


def ensure_group_data(args: RecipeArgs, scale: Scale, groups: Sequence[str], stem: str) -> Path:
    """``--data`` as it is, or the dataset of ``groups`` alone,
    ``<data-root>/<stem>-<scale>-n<N>-s<seed>-<groups key>[-<generator>]``, generated once: the
    shared dataset's towers (scene ``i`` of group ``g`` comes from the same seed whatever the
    other groups)."""
    from goalrl.towers.layout import index_path

    if args.data is not None:
        return Path(args.data)
    key = hashlib.sha256(",".join(groups).encode()).hexdigest()[:8]
    name = (f"{stem}-{args.scale}-n{scale.per_group}-s{args.seed}-{key}{generator_suffix(args)}"
            f"{camera_suffix(args.camera)}")
    out = Path(args.data_root) / name
    if not index_path(out).is_file():
        _generate(args, out, scale, tuple(groups))
    return out


def draw_view(args: RecipeArgs, data: Path, view: Any, size: int) -> Path:
    """``data`` drawn again from ``view`` (a ``goalrl.towers.views.View``) at ``size`` px, no
    physics rerun: ``<data-root>/views/<dataset>-<view>-<size>px`` (kept for the next run)."""
    from goalrl.towers.views import render_view

    out = Path(args.data_root) / "views" / f"{Path(data).name}-{view.name}-{size}px"
    render_view(data, out, view, size, workers=args.workers, progress=args.progress)
    return out


def ensure_natural_data(args: RecipeArgs, render_size: int) -> Path | None:
    """The natural-rate test set of the recipe's scale and ``--generator`` (generated or resumed;
    ``--natural-data`` as it is), None with ``--no-natural`` (``goalrl.experiments.natural_rate``)."""
    if args.no_natural:
        return None
    if args.natural_data is not None:
        return Path(args.natural_data)
    n = natural_per_group(args.scale, args.fingerprint)
    out = natural_folder(args.data_root, args.scale, args.seed, args.generator, n, args.camera)
    generate_dataset(out, n, render_size, args.seed + SEED_OFFSET, args.workers,
                     progress=args.progress, executor=args.executor, generator=args.generator,
                     fingerprint=args.fingerprint, natural_rate=True, camera=args.camera)
    return out


# --- a recipe's run ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Setup:
    """A stability recipe under way: its options (cut by ``fingerprint_args``), scale, dataset,
    natural-rate set (None: not asked for, or ``--no-natural``; ``natural_asked``: the recipe
    tests on one) and start time."""

    args: RecipeArgs
    scale: Scale
    data: Path
    natural: Path | None
    natural_asked: bool
    start: float

    def config(self, **more: Any) -> dict[str, Any]:
        """The results file's config: ``recipe_config``, the natural-rate set (when asked for)
        and ``more``."""
        natural = ({"natural_data": None if self.natural is None else str(self.natural)}
                   if self.natural_asked else {})
        return {**recipe_config(self.args, self.scale, self.data), **natural, **more}

    def write(self, name: str, rows: Sequence[Row], *, title: str, notes: str,
              extra: dict[str, Any] | None = None, **config: Any) -> None:
        """Write ``<results>/<name>.json`` / ``.md`` (``config``: the recipe's own config keys)."""
        write_results(name, rows, title=title, config=self.config(**config),
                      wall_time_s=time.perf_counter() - self.start, notes=notes,
                      out_dir=self.args.results, extra=extra)

    def ceilings(self, groups: Sequence[str]) -> dict[str, dict[str, Any]]:
        """The front-view ceilings of ``groups``' test split of the dataset
        (``goalrl.experiments.front_view``; measured afresh under ``--fingerprint``)."""
        a = self.args
        return front_view_ceilings(self.data, groups, a.runs, workers=a.workers,
                                   executor=a.executor, reuse=not a.fingerprint)

    def evaluate_natural(self, recipe: str, run_name: str,
                         groups: Sequence[str] | None) -> dict[str, Any] | None:
        """The run's accuracy report on ``groups`` of the natural-rate set (None without one)."""
        return evaluate_natural(run_folder(self.args, recipe, run_name), self.natural, groups)


def prepare(args: RecipeArgs, natural: bool = False, groups: Sequence[str] | None = None,
            stem: str = "") -> Setup:
    """Start a recipe: its options cut by ``fingerprint_args`` (once: read them from the
    ``Setup``), its scale, the shared dataset (``groups``: those groups' own dataset,
    ``ensure_group_data`` under ``stem``) and, with ``natural``, the natural-rate set."""
    start = time.perf_counter()
    args = fingerprint_args(args)
    scale = scale_of(args)
    data = ensure_data(args, scale) if groups is None else ensure_group_data(args, scale, groups,
                                                                             stem)
    nat = ensure_natural_data(args, scale.render_size) if natural else None
    return Setup(args, scale, data, nat, natural, start)


# --- training ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Spec:
    """One model a recipe trains: run name, groups (None = all), epochs, input kind, data cap and,
    for a two-view model, the side view of the data (``draw_view`` of ``View.side()``)."""

    run_name: str
    train_groups: list[str] | None
    test_groups: list[str] | None
    epochs: int
    masks: bool = False
    train_per_group: int | None = None
    side_data: Path | None = None


@dataclass(frozen=True)
class FitCell:
    """One model to train (a cell): its vision TrainConfig, whether an equal run is reused, and
    whether its report gets the model's ``model_fingerprint`` (``--fingerprint``)."""

    config: Any
    reuse: bool
    fingerprint: bool = False


def train_many(args: RecipeArgs, data: Path, recipe: str, specs: list[Spec]) -> list[dict[str, Any]]:
    """Train every spec as a cell (``--workers`` / ``--executor``); their test evaluations, in order.

    Each report is ``eval.json`` plus ``train_time_s`` and ``history``. With ``--reuse`` a run
    folder whose config.json equals the new config and whose recorded code is unchanged is
    evaluated as it is instead of retrained (a run without provenance.json is retrained).
    """
    cells = [FitCell(fit_config(args, data, recipe, spec), args.reuse, args.fingerprint)
             for spec in specs]
    return fit_cells(args, cells)


def fit_cells(args: RecipeArgs, cells: list[FitCell]) -> list[dict[str, Any]]:
    """Run ``fit_cell`` over ``cells`` (``--workers`` / ``--executor``); their reports, in order.
    Each run's code record goes into this process's provenance (the recipe's results file)."""
    reports = run_cells(fit_cell, cells, workers=args.workers, executor=args.executor)
    for report in reports:
        note_code(report.pop("code", None))
    return reports


def train_eval(
    args: RecipeArgs,
    data: Path,
    run_name: str,
    recipe: str,
    train_groups: list[str] | None,
    test_groups: list[str] | None,
    epochs: int,
    masks: bool = False,
    train_per_group: int | None = None,
) -> dict[str, Any]:
    """Train one model (run ``<runs>/<recipe>-<scale>/<run_name>``) as a one-cell ``train_many``."""
    spec = Spec(run_name, train_groups, test_groups, epochs, masks, train_per_group)
    return train_many(args, data, recipe, [spec])[0]


def run_folder(args: RecipeArgs, recipe: str, run_name: str) -> Path:
    """``<runs>/<recipe>-<scale>/<run_name>``: where a recipe's model run lives."""
    return Path(args.runs) / f"{recipe}-{args.scale}" / run_name


def fit_config(args: RecipeArgs, data: Path, recipe: str, spec: Spec) -> Any:
    """The vision ``TrainConfig`` of one spec (input side of the scale, the run's folder; bars
    only for one local worker)."""
    from goalrl.vision.config import TrainConfig

    return TrainConfig(
        data=str(data), out=str(run_folder(args, recipe, spec.run_name)),
        model=args.model, train_groups=spec.train_groups, test_groups=spec.test_groups,
        train_per_group=spec.train_per_group, epochs=spec.epochs,
        image_size=scale_of(args).image_size, masks=spec.masks, seed=args.seed,
        threads=args.threads, eval_every=max(1, spec.epochs // 6),
        progress=args.progress and args.workers <= 1 and args.executor == "local",
        extra={"recipe": recipe, "scale": args.scale},
        views=["front"] if spec.side_data is None else ["front", "side"],
        side_data=None if spec.side_data is None else str(spec.side_data),
    )


def fit_cell(cell: FitCell) -> dict[str, Any]:
    """Train (or, reusing, evaluate) one model; its eval report with train time, history, the
    run's code record and, for a fingerprint cell, its ``model_fingerprint`` (``fingerprint``)."""

    from goalrl.vision.predict import evaluate_run
    from goalrl.vision.train import PROVENANCE_NAME, fit

    cfg = cell.config
    run = Path(cfg.out)
    start = time.perf_counter()
    if cell.reuse and (run / "config.json").is_file() and _same(run, cfg):
        report = evaluate_run(run, cfg.data, cfg.test_groups, progress=False)
    else:
        report = fit(cfg)
    report["train_time_s"] = round(time.perf_counter() - start, 1)
    report["history"] = json.loads((run / "history.json").read_text())
    report["code"] = _recorded_code(run / PROVENANCE_NAME)
    if cell.fingerprint:
        report["fingerprint"] = model_fingerprint(run, cfg.data, cfg.test_groups)
    return report


def _recorded_code(path: Path) -> Any:
    return json.loads(path.read_text()).get("code") if path.is_file() else None


def _same(run: Path, cfg: Any) -> bool:
    """The run is a finished run of ``cfg`` (``TrainConfig.finished_in``) made by unchanged code."""
    from goalrl.vision.train import PROVENANCE_NAME

    return same_code(_recorded_code(run / PROVENANCE_NAME)) and cfg.finished_in(run)


# --- fingerprints ------------------------------------------------------------------------------


def model_fingerprint(run: Path, data: Path | str, groups: list[str] | None) -> dict[str, Any]:
    """``params_sha256`` of RUN's trained parameters and ``p_stable``, its P(stable) of every test
    scene of ``groups`` (None: all) of ``data``, by scene id: what a fingerprint compares."""
    from goalrl.vision.predict import load_model, predict_proba, run_split

    loaded = load_model(run)
    tensors = loaded.model.state_dict().values()
    params = hashlib.sha256(b"".join(t.detach().cpu().numpy().tobytes() for t in tensors))
    split = run_split(loaded, data, "test", groups, progress=False)  # two views: its side view
    probs = predict_proba(loaded.model, split.images)
    return {"params_sha256": params.hexdigest(),
            "p_stable": {str(i): float(p) for i, p in zip(split.ids, probs, strict=True)}}


def fingerprints(names: Sequence[str], reports: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """``{run name: model_fingerprint}`` of fingerprint cells' reports (``extra["fingerprint"]``)."""
    return {name: report["fingerprint"] for name, report in zip(names, reports, strict=True)}


def fingerprint_extra(args: RecipeArgs, names: Sequence[str],
                      reports: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """``{"fingerprint": fingerprints(names, reports)}`` under ``--fingerprint``, else nothing."""
    return {"fingerprint": fingerprints(names, reports)} if args.fingerprint else {}


# --- tables ------------------------------------------------------------------------------------


def percent(x: float) -> float:
    """A fraction as a percentage rounded to 0.1."""
    return round(100.0 * x, 1)


def slim(report: dict[str, Any], *more: str) -> dict[str, Any]:
    """The parts of a model's report a results file keeps: accuracy, n, train time, history (and
    ``more`` keys), those it has."""
    keep = ("accuracy", "n", *more, "train_time_s", "history")
    return {k: report[k] for k in keep if k in report}


def column_row(group: str, reports: dict[str, dict[str, Any]],
               ceilings: dict[str, dict[str, Any]]) -> Row:
    """One group's row of a table whose columns are settings of the intra-group cell (views,
    resolution): the accuracy of each column's report, the front-view ceiling, the majority
    baseline (the first report's), beside the paper's intra-group number."""
    ours: dict[str, float | None] = {column: percent(r["accuracy"]) for column, r in reports.items()}
    first = next(iter(reports.values()))
    ours["front-view ceiling"] = ceiling_percent(ceilings, group)
    ours["majority"] = percent(first["majority_baseline_per_group"][group])
    cited = stability_value(INTRA, group)
    return Row(group, ours, {"intra-group": cited})


def scenes_found(data: Path) -> dict[str, dict[str, int]]:
    """Per group of ``data``'s index, its train and test scenes ({} without an index)."""
    from goalrl.towers.layout import index_path, read_index

    found: dict[str, dict[str, int]] = {}
    if not index_path(data).is_file():
        return found
    for row in read_index(data):
        found.setdefault(row["group"], {"train": 0, "test": 0})[row["split"]] += 1
    return found


def recipe_config(args: RecipeArgs, scale: Scale, data: Path) -> dict[str, Any]:
    """The provenance block stored with a recipe's results (with the scenes actually found; the
    generator when the recipe chose the dataset, not ``--data``)."""
    return {
        "scenes_found": scenes_found(data),
        "scale": args.scale, "seed": args.seed, "model": args.model, "data": str(data),
        "per_group": scale.per_group, "train_per_group": scale.per_group // 2,
        "render_size": scale.render_size, "image_size": scale.image_size,
        "epochs": scale.epochs, "intra_epochs": scale.intra_epochs, "threads": args.threads,
        **({"generator": args.generator, "camera": args.camera} if args.data is None else {}),
        **args.marks(),
    }


# --- command line ------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    """Generate (or resume) a stability dataset; ``--rebuild-index``: index what a stopped run
    finished."""
    from goalrl.towers.writer import index_finished

    p = argparse.ArgumentParser(prog="python -m goalrl.experiments.stability",
                                description="Generate (or resume) a stability dataset of all "
                                            "16 scene groups.")
    p.add_argument("out", type=Path)
    p.add_argument("--per-group", type=int, required=True)
    p.add_argument("--image-size", type=int, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=1, help="scenes generated at once")
    p.add_argument("--executor", choices=EXECUTORS, default="local", help="local processes or Ray")
    p.add_argument("--rebuild-index", action="store_true",
                   help="only index the scenes finished so far (a stopped run)")
    a = p.parse_args(argv)
    if a.rebuild_index:
        print(f"{index_finished(a.out)} rows")
        return 0
    generate_dataset(a.out, a.per_group, a.image_size, a.seed, a.workers, executor=a.executor)
    return 0


if __name__ == "__main__":
    sys.exit(main())
