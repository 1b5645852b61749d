"""Every stability recipe at smoke scale on one shared tiny 16-group dataset: results files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from goalrl.core.paper import CROSS, GENERALIZATION, INTRA, stability_value
from goalrl.core.provenance import code_changes
from goalrl.core.results import render
from goalrl.experiments.natural_rate import NATURAL_PER_GROUP
from goalrl.experiments.recipe_args import RecipeArgs, parse_recipe
from goalrl.experiments.stability import (
    SCALES,
    dataset_folder,
    generate_dataset,
    scale_of,
    stability_parser,
)
from goalrl.towers.jobs import DEFAULT_CAMERA
from goalrl.towers.layout import read_index
from goalrl.towers.placement_groups import PLACEMENT_GROUPS
from goalrl.towers.sampling import SCENE_GROUPS

RECIPES = {
    "stability_intra_group": 12,
    "stability_cross_group": 2,
    "stability_generalization": 17,
    "stability_cam": 4,
    "stability_natural_rate": 17,  # after the generalization and intra-group recipes: reads their runs
}
EXTRA_ARGS = {"stability_generalization": ("--train-seeds", "0,1")}  # a spread over two seeds


@pytest.fixture(scope="module")
def roots(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The smoke dataset where the recipes look for it, generated once for all recipes."""
    base = tmp_path_factory.mktemp("recipes")
    smoke = SCALES["smoke"]
    data = dataset_folder(base / "data", "smoke", smoke.per_group, 0, camera=DEFAULT_CAMERA)
    generate_dataset(data, smoke.per_group, smoke.render_size, seed=0, workers=1, progress=False)
    return {"data": base / "data", "runs": base / "runs", "out": base / "results"}


def run_recipe(name: str, roots: dict[str, Path], load_recipe, *extra: str) -> dict:
    argv = ["--scale", "smoke", "--data-root", str(roots["data"]), "--runs",
            str(roots["runs"]), "--results", str(roots["out"]), "--no-progress", *extra]
    assert load_recipe(name).main(argv) == 0
    return json.loads((roots["out"] / f"{name}.json").read_text())


def run_eval(roots: dict[str, Path], recipe: str, run: str, name: str = "eval.json") -> dict:
    return json.loads((roots["runs"] / f"{recipe}-smoke" / run / name).read_text())


def check_natural(ours: dict, natural: dict, group: str, payload: dict) -> None:
    """The natural cells are the run's eval_natural.json on that group of the natural-rate set."""
    assert ours["natural"] == pytest.approx(100 * natural["accuracy_per_group"][group], abs=0.051)
    assert ours["natural majority"] == pytest.approx(
        100 * natural["majority_baseline_per_group"][group], abs=0.051)
    assert natural["data"] == payload["config"]["natural_data"] != payload["config"]["data"]
    assert natural["n_per_group"][group] == NATURAL_PER_GROUP["smoke"]  # both splits


def check_ceiling(ours: dict, group: str, roots: dict[str, Path]) -> None:
    """3D groups: 100 % minus the depth-only share of the test split; 2D groups: '-'."""
    if "-3D-" not in group:
        assert ours["front-view ceiling"] is None
        return
    name = "stability-smoke-dropper-n4-s0-group-test.json"  # the group camera's dataset
    cached = json.loads((roots["runs"] / "front_view" / name).read_text())["groups"][group]
    assert 0 <= cached["depth_only"] <= cached["unstable"] <= cached["n"] == 2
    assert ours["front-view ceiling"] == pytest.approx(100 * (1 - cached["depth_only"] / 2))


@pytest.mark.parametrize("name", list(RECIPES))
def test_recipe_smoke(name: str, roots: dict[str, Path], load_recipe, capsys) -> None:
    payload = run_recipe(name, roots, load_recipe, *EXTRA_ARGS.get(name, ()))
    assert "cam/flow" not in capsys.readouterr().err  # --no-progress: no bar
    assert len(payload["rows"]) == RECIPES[name]
    assert payload["config"]["scale"] == "smoke"
    assert code_changes(payload["provenance"]["code"]) == []  # made by today's code, and says so
    assert f"recipes/{name}.py" in payload["provenance"]["code"]["files"]
    assert render(payload) == (roots["out"] / f"{name}.md").read_text()
    CHECKS[name](payload, roots)


def check_intra(payload: dict, roots: dict[str, Path]) -> None:
    """Each row is its own run's eval.json, in percent, beside the paper's cell for the group."""
    for row in payload["rows"]:
        ev = run_eval(roots, "stability_intra_group", row["label"])
        assert row["ours"]["accuracy"] == pytest.approx(100 * ev["accuracy"])
        assert row["ours"]["majority"] == pytest.approx(
            100 * ev["majority_baseline_per_group"][row["label"]])
        assert row["paper"]["accuracy"] == stability_value(INTRA, row["label"])
        natural = run_eval(roots, "stability_intra_group", row["label"], "eval_natural.json")
        check_natural(row["ours"], natural, row["label"], payload)
        check_ceiling(row["ours"], row["label"], roots)


def check_cross(payload: dict, roots: dict[str, Path]) -> None:
    assert [r["label"] for r in payload["rows"]] == ["simple -> complex", "complex -> simple"]
    for row in payload["rows"]:
        ev = run_eval(roots, "stability_cross_group", row["label"].replace(" -> ", "-to-"))
        assert row["ours"]["accuracy"] == pytest.approx(100 * ev["accuracy"])
        assert row["paper"]["accuracy"] == CROSS[row["label"]]
        natural = run_eval(roots, "stability_cross_group", row["label"].replace(" -> ", "-to-"),
                           "eval_natural.json")
        assert row["ours"]["natural"] == pytest.approx(100 * natural["accuracy"], abs=0.051)


def check_generalization(payload: dict, roots: dict[str, Path]) -> None:
    """Each cell is the mean (and std) over the two seeds' runs: rgb / mask, then rgb-s1 / mask-s1."""
    assert payload["config"]["train_seeds"] == [0, 1]
    evals = {kind: [run_eval(roots, "stability_generalization", run)
                    for run in (kind, f"{kind}-s1")] for kind in ("rgb", "mask")}
    assert [json.loads((roots["runs"] / "stability_generalization-smoke" / run / "config.json")
                       .read_text())["seed"] for run in ("rgb", "rgb-s1")] == [0, 1]
    groups = [r for r in payload["rows"] if r["label"] in SCENE_GROUPS]
    assert groups and {r["label"] for r in groups} <= set(evals["rgb"][0]["accuracy_per_group"])
    for row in groups:
        for kind, column in (("rgb", "RGB"), ("mask", "mask")):
            accs = [100 * e["accuracy_per_group"][row["label"]] for e in evals[kind]]
            assert row["ours"][column] == pytest.approx(sum(accs) / 2, abs=0.051)
            assert row["spread"][column] == pytest.approx(abs(accs[0] - accs[1]) / 2, abs=0.051)
        assert row["paper"]["RGB"] == stability_value(GENERALIZATION, row["label"])
        check_ceiling(row["ours"], row["label"], roots)


def check_cam(payload: dict, roots: dict[str, Path]) -> None:
    rows = {r["label"]: r["ours"] for r in payload["rows"]}
    assert "CAM (unstable) vs flow" in rows and any(k.startswith("chance") for k in rows)
    for ours in rows.values():
        assert -1.0 <= ours["pearson"] <= 1.0 and 0.0 <= ours["top-20% IoU"] <= 1.0
    with Image.open(roots["out"] / "stability_cam.png") as im:
        im.load()  # a whole PNG, not just bytes
        assert min(im.size) >= 100


def check_natural_rate(payload: dict, roots: dict[str, Path]) -> None:
    """The 0.5-threshold cells equal the generalization runs' eval_natural.json (another code path);
    the priors are the training dataset's summary.json, not the test labels."""
    summary = json.loads((Path(payload["config"]["data"]) / "summary.json").read_text())["groups"]
    assert payload["config"]["priors"] == {g: s["natural_stable_rate"] for g, s in summary.items()}
    evals = [run_eval(roots, "stability_generalization", run, "eval_natural.json")
             for run in ("rgb", "rgb-s1")]
    for row in payload["rows"][:-1]:
        accs = [100 * e["accuracy_per_group"][row["label"]] for e in evals]
        assert row["ours"]["natural"] == pytest.approx(sum(accs) / 2, abs=0.051)
        assert row["ours"]["prior (train data)"] == pytest.approx(
            100 * summary[row["label"]]["natural_stable_rate"], abs=0.051)
        assert 0.0 <= row["ours"]["natural, prior-corrected"] <= 100.0
        assert row["paper"]["natural"] == stability_value(GENERALIZATION, row["label"])
    assert payload["rows"][-1]["label"] == "mean of groups"


CHECKS = {"stability_intra_group": check_intra, "stability_cross_group": check_cross,
          "stability_generalization": check_generalization, "stability_cam": check_cam,
          "stability_natural_rate": check_natural_rate}


def test_reuse_gives_the_same_table_without_training(roots: dict[str, Path], load_recipe) -> None:
    first = run_recipe("stability_cross_group", roots, load_recipe)
    model = roots["runs"] / "stability_cross_group-smoke" / "simple-to-complex" / "model.pt"
    stamp = model.stat().st_mtime_ns
    again = run_recipe("stability_cross_group", roots, load_recipe, "--reuse")
    assert again["rows"] == first["rows"]
    assert model.stat().st_mtime_ns == stamp  # evaluated, not trained again


def parse_args(argv: list[str]) -> RecipeArgs:
    """The options of a stability recipe's parser."""
    return parse_recipe(stability_parser("x"), argv)


def test_paper_tables_and_scale_overrides() -> None:
    assert stability_value({"2D-Uni": (93.0, 88.8, 76.4, 71.2)}, "10B-2D-Uni") == 76.4
    assert stability_value({"2D-Uni": (93.0, 88.8, 76.4, 71.2)}, "10B-3D-Uni") is None
    args = parse_args(["--scale", "paper", "--epochs", "3"])
    assert scale_of(args).per_group == 1000 and scale_of(args).epochs == 3
    assert len(SCENE_GROUPS) == 16


def test_shared_flags_defaults_old_spellings_and_model_choice(capsys) -> None:
    args = parse_args([])
    assert (args.runs, args.results, args.workers, args.executor) == (
        Path("runs"), Path("results"), 1, "local")
    old = parse_args(["--runs-root", "r", "--out-dir", "o", "--jobs", "2"])  # hidden aliases
    assert (old.runs, old.results, old.workers) == (Path("r"), Path("o"), 2)
    assert parse_args(["--model", "resnet"]).model == "resnet"
    with pytest.raises(SystemExit):
        parse_args(["--model", "alexnet"])
    assert "unknown model 'alexnet'; choose one of resnet, vgg" in capsys.readouterr().err


def test_single_block_recipe_smoke_trains_on_towers_and_placement_groups(
    tmp_path: Path, load_recipe
) -> None:
    recipe = load_recipe("single_block_stacking")
    argv = ["--scale", "smoke", "--data-root", str(tmp_path / "data"), "--runs",
            str(tmp_path / "runs"), "--results", str(tmp_path / "results")]
    assert recipe.main(argv) == 0
    payload = json.loads((tmp_path / "results" / "single_block_stacking.json").read_text())
    assert payload["rows"][-1]["label"].startswith("all candidates")
    assert len(payload["rows"]) == 3  # scene 1 H, scene 1 V, all candidates
    found = payload["config"]["scenes_found"]
    assert sorted(found["placement"]) == sorted(PLACEMENT_GROUPS)
    assert sorted(found["towers"]) == sorted(recipe.SOURCES["towers"])
    assert payload["config"]["per_group"] == 4 and payload["config"]["image_size"] == 128
    assert "prediction, placement-trained" in payload["rows"][-1]["ours"]
    assert (tmp_path / "results" / "single_block_stacking_scene0.png").stat().st_size > 1000
    for source in recipe.SOURCES:  # every training mask at the one scale
        rows = read_index(tmp_path / "data" / f"single-block-{source}-smoke-n4-s0-window")
        assert {r["pixels_per_metre"] for r in rows} == {8.0}


def test_prior_correction_moves_the_threshold_to_one_minus_the_prior(load_recipe) -> None:
    recipe = load_recipe("stability_natural_rate")
    probs, labels = np.array([0.3, 0.6, 0.05]), np.array([1, 1, 0])
    assert recipe.accuracies(probs, labels, 0.9) == pytest.approx((2 / 3, 1.0))  # 0.5, then 0.1
    assert recipe.accuracies(probs, labels, 0.5) == pytest.approx((2 / 3, 2 / 3))  # 50 %: no change
    assert recipe.accuracies(np.array([0.2, 0.8]), np.array([1, 1]), 0.9)[1] == 1.0
    assert recipe.accuracies(np.array([0.2, 0.8]), np.array([0, 0]), 0.1) == (0.5, 1.0)  # t = 0.9
