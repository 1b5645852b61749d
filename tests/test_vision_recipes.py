"""Every stability recipe at smoke scale on one shared tiny 16-group dataset: results files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from goalrl.experiments.stability_data import dataset_folder, generate_dataset  # noqa: E402
from goalrl.experiments.stability_recipes import SCALES, paper_value, parse_args, scale_of  # noqa: E402
from goalrl.towers.placement_groups import PLACEMENT_GROUPS  # noqa: E402
from goalrl.towers.sampling import SCENE_GROUPS  # noqa: E402

RECIPES = {
    "stability_intra_group": 12,
    "stability_cross_group": 2,
    "stability_generalization": 17,
    "stability_cam": 4,
}


@pytest.fixture(scope="module")
def roots(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The smoke dataset where the recipes look for it, generated once for all recipes."""
    base = tmp_path_factory.mktemp("recipes")
    smoke = SCALES["smoke"]
    data = dataset_folder(base / "data", "smoke", smoke.per_group, 0)
    generate_dataset(data, smoke.per_group, smoke.render_size, seed=0, workers=1, progress=False)
    return {"data": base / "data", "runs": base / "runs", "out": base / "results"}


@pytest.mark.parametrize("name", list(RECIPES))
def test_recipe_smoke(name: str, roots: dict[str, Path], load_recipe) -> None:
    recipe = load_recipe(name)
    argv = ["--scale", "smoke", "--data-root", str(roots["data"]), "--runs",
            str(roots["runs"]), "--results", str(roots["out"])]
    assert recipe.main(argv) == 0
    payload = json.loads((roots["out"] / f"{name}.json").read_text())
    assert len(payload["rows"]) == RECIPES[name]
    assert payload["config"]["scale"] == "smoke"
    assert (roots["out"] / f"{name}.md").read_text().startswith("# ")
    for row in payload["rows"]:
        assert all(v is None or -1.0 <= v <= 100.0 for v in row["ours"].values())
    if name == "stability_cam":
        assert (roots["out"] / "stability_cam.png").stat().st_size > 1000


def test_paper_tables_and_scale_overrides() -> None:
    assert paper_value({"2D-Uni": (93.0, 88.8, 76.4, 71.2)}, "10B-2D-Uni") == 76.4
    assert paper_value({"2D-Uni": (93.0, 88.8, 76.4, 71.2)}, "10B-3D-Uni") is None
    args = parse_args("x", ["--scale", "paper", "--epochs", "3"])
    assert scale_of(args).per_group == 1000 and scale_of(args).epochs == 3
    assert len(SCENE_GROUPS) == 16


def test_shared_flags_defaults_old_spellings_and_model_choice(capsys) -> None:
    args = parse_args("x", [])
    assert (args.runs, args.results, args.workers, args.executor) == (
        Path("runs"), Path("results"), 1, "local")
    old = parse_args("x", ["--runs-root", "r", "--out-dir", "o", "--jobs", "2"])  # hidden aliases
    assert (old.runs, old.results, old.workers) == (Path("r"), Path("o"), 2)
    assert parse_args("x", ["--model", "resnet"]).model == "resnet"
    with pytest.raises(SystemExit):
        parse_args("x", ["--model", "alexnet"])
    assert "unknown model 'alexnet'; choose one of resnet, vgg" in capsys.readouterr().err


def test_single_block_recipe_smoke_trains_on_placement_groups(tmp_path: Path, load_recipe) -> None:
    recipe = load_recipe("single_block_stacking")
    argv = ["--scale", "smoke", "--data-root", str(tmp_path / "data"), "--runs",
            str(tmp_path / "runs"), "--results", str(tmp_path / "results")]
    assert recipe.main(argv) == 0
    payload = json.loads((tmp_path / "results" / "single_block_stacking.json").read_text())
    assert [r["label"] for r in payload["rows"]][-1] == "all candidates"
    assert len(payload["rows"]) == 3  # scene 1 H, scene 1 V, all candidates
    assert sorted(payload["config"]["scenes_found"]) == sorted(PLACEMENT_GROUPS)
    assert payload["config"]["per_group"] == 4
    assert (tmp_path / "results" / "single_block_stacking_scene0.png").stat().st_size > 1000
