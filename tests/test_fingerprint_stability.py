"""The stability recipes under --fingerprint: the scale's cells at a tiny budget, afresh, the same
outputs twice, each model's parameter hash and per-scene P(stable) among them."""

from __future__ import annotations

import json
from pathlib import Path

from goalrl.core.fingerprint import outputs
from goalrl.experiments.natural_rate import natural_folder
from goalrl.experiments.recipe_args import RecipeArgs, parse_recipe
from goalrl.experiments.stability import (
    FINGERPRINT_PER_GROUP,
    SCALES,
    dataset_folder,
    fingerprint_args,
    scale_of,
    stability_parser,
)
from goalrl.towers.sampling import DEFAULT_GENERATOR


def parse_args(argv: list[str]) -> RecipeArgs:
    return parse_recipe(stability_parser(""), argv)


def _replay(load_recipe, name: str, root: Path, *args: str) -> dict:
    dirs = ["--runs", str(root / "runs"), "--results", str(root / "results"),
            "--data-root", str(root / "data"), "--workers", "1", "--no-progress"]
    assert load_recipe(name).main(["--scale", "smoke", *args, "--fingerprint", *dirs]) == 0
    return json.loads((root / "results" / f"{name}.json").read_text())


def test_the_fingerprint_scale_keeps_the_sizes_and_drops_finished_data_and_runs(tmp_path) -> None:
    argv = ["--scale", "paper", "--per-group", "4000", "--epochs", "9", "--data", "somewhere",
            "--reuse", "--runs", str(tmp_path / "runs"), "--data-root", str(tmp_path / "data")]
    (tmp_path / "runs" / "fingerprint" / "old").mkdir(parents=True)
    plain, cut = parse_args(argv), fingerprint_args(parse_args([*argv, "--fingerprint"]))
    assert fingerprint_args(plain) is plain and scale_of(plain).per_group == 4000
    paper, scale = SCALES["paper"], scale_of(cut)
    assert (scale.render_size, scale.image_size) == (paper.render_size, paper.image_size)
    assert scale.per_group == FINGERPRINT_PER_GROUP and scale.epochs == scale.intra_epochs == 1
    assert cut.data is None and not cut.reuse and not (tmp_path / "runs" / "fingerprint").exists()
    assert cut.runs == tmp_path / "runs" / "fingerprint"


def test_the_generator_flag_defaults_to_todays_folders_and_names_another() -> None:
    assert parse_args([]).generator == DEFAULT_GENERATOR
    assert parse_args(["--generator", "column"]).generator == "column"
    assert dataset_folder(Path("d"), "paper", 1000, 0).name == "stability-paper-dropper-n1000-s0"
    assert natural_folder(Path("d"), "paper", 0, "column").name == "stability-paper-column-natural-n400-s1"


def test_cross_group_fingerprint_is_the_same_twice_and_holds_each_models_hash(
    tmp_path, load_recipe
) -> None:
    first, second = (_replay(load_recipe, "stability_cross_group", tmp_path / str(k), "--no-natural")
                     for k in range(2))
    assert outputs(first) == outputs(second)
    assert first["config"]["fingerprint"] is True and first["config"]["generator"] == "dropper"
    models = first["extra"]["fingerprint"]
    assert set(models) == {"simple-to-complex", "complex-to-simple"}
    assert all(len(m["params_sha256"]) == 64 and m["p_stable"] for m in models.values())
    assert len(models["simple-to-complex"]["p_stable"]) == 8 * FINGERPRINT_PER_GROUP // 2


def test_views_fingerprint_is_the_same_twice_for_every_view(tmp_path, load_recipe) -> None:
    args = ("--groups", "4B-3D-Uni", "--views", "e12-full,e30-w16m", "--data", "ignored")
    first, second = (_replay(load_recipe, "stability_views", tmp_path / str(k), *args)
                     for k in range(2))
    assert outputs(first) == outputs(second)
    assert set(first["extra"]["fingerprint"]) == {"e12-full/4B-3D-Uni", "e30-w16m/4B-3D-Uni"}
