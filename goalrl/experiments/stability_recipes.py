"""Shared parts of the stability recipes: scales, the cached dataset, train + evaluate, paper numbers.

All stability recipes of one scale share one dataset with all 16 scene groups,
``<data-root>/stability-<scale>-<generator>-n<N>-s<seed>`` (``stability_data.dataset_folder``;
generated once through ``goalrl data generate``, then reused), so the intra-group, cross-group,
generalization and CAM recipes see the same fixed 50/50 split, as in the paper. Runs go to
``<runs>/<recipe>-<scale>/<run name>``; each model is a cell of ``goalrl.experiments.cells``
(``--workers`` processes or ``--executor ray`` tasks). ``--generator NAME`` picks the towers of the
generated datasets (``goalrl.towers.sampling.GENERATORS``; default the ``DEFAULT_GENERATOR``).

``--fingerprint`` (``goalrl.core.fingerprint``): the scale's cells (groups, variants, seeds, render
and input sizes) at a tiny budget (``fingerprint_scale``: ``FINGERPRINT_PER_GROUP`` scenes per
group, ``FINGERPRINT_EPOCHS`` epochs, a shorter simulation), on datasets and runs generated afresh
under ``<data-root>/fingerprint`` and ``<runs>/fingerprint`` (``fingerprint_args``: ``--data``,
``--natural-data`` and ``--reuse`` are ignored); each model's parameter hash and per-scene P(stable)
go into the results (``model_fingerprint``, ``fingerprints``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from goalrl.core.flags import RegistryChoice
from goalrl.core.provenance import note_code, same_code
from goalrl.experiments.cells import run_cells
from goalrl.experiments.parser import recipe_parser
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

BLOCKS = (4, 6, 10, 14)
SIMPLE = [g for g in SCENE_GROUPS if g.split("B-")[0] in ("4", "6")]
COMPLEX = [g for g in SCENE_GROUPS if g.split("B-")[0] in ("10", "14")]

# Paper, "Prediction Performance" (accuracy %, VGG fine-tuned on 800 px renders).
PAPER_INTRA = {
    "2D-Uni": (93.0, 88.8, 76.4, 71.2),
    "3D-Uni": (99.2, 91.6, 68.4, 57.0),
    "2D-NonUni": (93.2, 88.0, 69.8, 74.8),
}
INTRA_GROUPS = [f"{n}B-{variant}" for variant in PAPER_INTRA for n in BLOCKS]  # the intra table's
PAPER_CROSS = {"simple -> complex": 69.9, "complex -> simple": 86.9}
PAPER_GENERAL = {
    "2D-Uni": (93.2, 89.0, 83.4, 82.4),
    "3D-Uni": (99.0, 94.8, 76.0, 67.2),
    "2D-NonUni": (95.4, 87.8, 77.2, 78.4),
    "3D-NonUni": (99.8, 93.0, 74.8, 66.2),
}


def paper_value(table: dict[str, tuple[float, ...]], group: str) -> float | None:
    """The paper's number for ``group`` (e.g. "10B-2D-Uni") in a by-variant table, or None."""
    n, variant = group.split("B-", 1)
    if variant not in table:
        return None
    return table[variant][BLOCKS.index(int(n))]


def stability_parser(description: str) -> argparse.ArgumentParser:
    """The recipe parser with the stability flags and ``--generator``; a recipe adds its own
    flags, then parses (and passes the options through ``fingerprint_args``)."""
    p = recipe_parser(description, scales=tuple(SCALES), seeds=False, stability=True)
    p.add_argument("--generator", type=RegistryChoice("generator", GENERATORS.names),
                   default=DEFAULT_GENERATOR, metavar="|".join(GENERATORS.names()),
                   help="tower generator of the generated datasets")
    return p


def fingerprint_args(args: argparse.Namespace) -> argparse.Namespace:
    """The options as given; under ``--fingerprint`` a copy that reads and writes only a replay's
    own folders, emptied first (``<data-root>/fingerprint``, ``<runs>/fingerprint``), with
    ``--data``, ``--natural-data`` and ``--reuse`` dropped: nothing finished is reused."""
    if not args.fingerprint:
        return args
    changes = {"data": None, "reuse": False, "data_root": _fresh(args.data_root),
               "runs": _fresh(args.runs)}
    if hasattr(args, "natural_data"):
        changes["natural_data"] = None
    return argparse.Namespace(**{**vars(args), **changes})


def _fresh(root: Path) -> Path:
    folder = Path(root) / FINGERPRINT_FOLDER
    shutil.rmtree(folder, ignore_errors=True)
    return folder


def parse_args(description: str, argv: list[str] | None = None) -> argparse.Namespace:
    """The options every stability recipe takes (``stability_parser`` parsed)."""
    return stability_parser(description).parse_args(argv)


def scale_of(args: argparse.Namespace) -> Scale:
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


def train_cap(args: argparse.Namespace, n: int) -> int:
    """Train scenes per group of a smaller-data cell: ``n``, at most ``FINGERPRINT_TRAIN_CAP``
    under ``--fingerprint``."""
    return min(n, FINGERPRINT_TRAIN_CAP) if args.fingerprint else n


def generator_suffix(args: argparse.Namespace) -> str:
    """``-<generator>`` for a dataset folder name of a ``--generator`` other than the default
    (the default's names stay as they were)."""
    return "" if args.generator == DEFAULT_GENERATOR else f"-{args.generator}"


def ensure_data(args: argparse.Namespace, scale: Scale) -> Path:
    """Generate (or reuse) the shared 16-group dataset of this scale and ``--generator``; return
    its folder.

    ``--data DIR`` skips generation and uses DIR as it is (e.g. a partly generated folder whose
    index was rebuilt); the recipes report the per-group counts they actually found.
    """
    from goalrl.experiments.stability_data import dataset_folder, generate_dataset
    from goalrl.towers.layout import index_path

    if args.data is not None:
        return args.data
    out = dataset_folder(args.data_root, args.scale, scale.per_group, args.seed, args.generator)
    index = index_path(out)
    if index.is_file() and _count_lines(index) >= scale.per_group * len(SCENE_GROUPS):
        return out
    generate_dataset(out, scale.per_group, scale.render_size, args.seed, args.workers,
                     executor=args.executor, progress=not args.no_progress,
                     generator=args.generator, fingerprint=args.fingerprint)
    return out


def _count_lines(path: Path) -> int:
    with path.open() as fh:
        return sum(1 for line in fh if line.strip())


@dataclass(frozen=True)
class Spec:
    """One model a recipe trains: run name, groups (None = all), epochs, input kind, data cap."""

    run_name: str
    train_groups: list[str] | None
    test_groups: list[str] | None
    epochs: int
    masks: bool = False
    train_per_group: int | None = None


@dataclass(frozen=True)
class FitCell:
    """One model to train (a cell): its vision TrainConfig, whether an equal run is reused, and
    whether its report gets the model's ``model_fingerprint`` (``--fingerprint``)."""

    config: Any
    reuse: bool
    fingerprint: bool = False


def train_many(
    args: argparse.Namespace, data: Path, recipe: str, specs: list[Spec]
) -> list[dict[str, Any]]:
    """Train every spec as a cell (``--workers`` / ``--executor``); their test evaluations, in order.

    Each report is ``eval.json`` plus ``train_time_s`` and ``history``. With ``--reuse`` a run
    folder whose config.json equals the new config and whose recorded code is unchanged is
    evaluated as it is instead of retrained (a run without provenance.json is retrained). Each
    run's code record goes into this process's provenance (the recipe's results file).
    """
    cells = [FitCell(_config(args, data, recipe, spec), args.reuse, args.fingerprint)
             for spec in specs]
    reports = run_cells(fit_cell, cells, workers=args.workers, executor=args.executor)
    for report in reports:
        note_code(report.pop("code", None))
    return reports


def train_eval(
    args: argparse.Namespace,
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


def run_folder(args: argparse.Namespace, recipe: str, run_name: str) -> Path:
    """``<runs>/<recipe>-<scale>/<run_name>``: where a recipe's model run lives."""
    return Path(args.runs) / f"{recipe}-{args.scale}" / run_name


def _config(args: argparse.Namespace, data: Path, recipe: str, spec: Spec) -> Any:
    from goalrl.vision.config import TrainConfig

    return TrainConfig(
        data=str(data), out=str(run_folder(args, recipe, spec.run_name)),
        model=args.model, train_groups=spec.train_groups, test_groups=spec.test_groups,
        train_per_group=spec.train_per_group, epochs=spec.epochs,
        image_size=scale_of(args).image_size, masks=spec.masks, seed=args.seed,
        threads=args.threads, eval_every=max(1, spec.epochs // 6),
        progress=not args.no_progress and args.workers <= 1 and args.executor == "local",
        extra={"recipe": recipe, "scale": args.scale},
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


def model_fingerprint(run: Path, data: Path | str, groups: list[str] | None) -> dict[str, Any]:
    """``params_sha256`` of RUN's trained parameters and ``p_stable``, its P(stable) of every test
    scene of ``groups`` (None: all) of ``data``, by scene id: what a fingerprint compares."""
    from goalrl.vision.data import load_split
    from goalrl.vision.predict import load_model, predict_proba

    loaded = load_model(run)
    tensors = loaded.model.state_dict().values()
    params = hashlib.sha256(b"".join(t.detach().cpu().numpy().tobytes() for t in tensors))
    split = load_split(data, "test", groups, loaded.image_size, loaded.masks, progress=False)
    probs = predict_proba(loaded.model, split.images)
    return {"params_sha256": params.hexdigest(),
            "p_stable": {str(i): float(p) for i, p in zip(split.ids, probs, strict=True)}}


def fingerprints(names: list[str], reports: list[dict[str, Any]]) -> dict[str, Any]:
    """``{run name: model_fingerprint}`` of fingerprint cells' reports (``extra["fingerprint"]``)."""
    return {name: report["fingerprint"] for name, report in zip(names, reports, strict=True)}


def _recorded_code(path: Path) -> Any:
    return json.loads(path.read_text()).get("code") if path.is_file() else None


def _same(run: Path, cfg: Any) -> bool:
    """The run is a finished run of ``cfg`` (``TrainConfig.finished_in``) made by unchanged code."""
    from goalrl.vision.train import PROVENANCE_NAME

    return same_code(_recorded_code(run / PROVENANCE_NAME)) and cfg.finished_in(run)


def percent(x: float) -> float:
    """A fraction as a percentage rounded to 0.1."""
    return round(100.0 * x, 1)


def recipe_config(args: argparse.Namespace, scale: Scale, data: Path) -> dict[str, Any]:
    """The provenance block stored with a recipe's results (with the scenes actually found; the
    generator when the recipe chose the dataset, not ``--data``)."""
    from goalrl.towers.layout import read_index

    found: dict[str, dict[str, int]] = {}
    for row in read_index(data):
        split_counts = found.setdefault(row["group"], {"train": 0, "test": 0})
        split_counts[row["split"]] += 1
    return {
        "scenes_found": found,
        "scale": args.scale, "seed": args.seed, "model": args.model, "data": str(data),
        "per_group": scale.per_group, "train_per_group": scale.per_group // 2,
        "render_size": scale.render_size, "image_size": scale.image_size,
        "epochs": scale.epochs, "intra_epochs": scale.intra_epochs, "threads": args.threads,
        **({"generator": args.generator} if args.data is None else {}),
        **({"fingerprint": True} if args.fingerprint else {}),
    }
