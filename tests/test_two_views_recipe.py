"""recipes/stability_two_views.py: per group a front-only and a front + side model, intra-group."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from goalrl.core.fingerprint import outputs
from goalrl.core.paper import INTRA, stability_value
from goalrl.core.results import render
from goalrl.towers.views import view_of
from goalrl.towers.writer import GenerateConfig, generate

GROUP = "4B-3D-Uni"


def _run(load_recipe, root: Path, *args: str) -> dict:
    dirs = ["--data-root", str(root / "data"), "--runs", str(root / "runs"), "--results",
            str(root / "results"), "--no-progress"]
    assert load_recipe("stability_two_views").main(["--scale", "smoke", *args, *dirs]) == 0
    return json.loads((root / "results" / "stability_two_views.json").read_text())


def test_two_views_recipe_smoke_puts_both_models_beside_the_paper(tmp_path, load_recipe) -> None:
    data = tmp_path / "tiny"  # --data: one group of 4 scenes, a short simulation
    generate(data, GenerateConfig(groups=(GROUP,), per_group=4, image_size=32, seed=0,
                                  seconds=1.0, hz=250), workers=1, progress=False)
    payload = _run(load_recipe, tmp_path, "--groups", GROUP, "--data", str(data))
    (row,) = payload["rows"]
    assert row["label"] == GROUP and row["paper"] == {"intra-group": stability_value(INTRA, GROUP)}
    assert set(row["ours"]) == {"front + side", "intra-group", "front-view ceiling", "majority"}
    runs = tmp_path / "runs" / "stability_two_views-smoke"
    both = json.loads((runs / "front-side" / GROUP / "eval.json").read_text())
    front = json.loads((runs / "front" / GROUP / "eval.json").read_text())
    assert row["ours"]["front + side"] == pytest.approx(100 * both["accuracy"], abs=0.051)
    assert row["ours"]["intra-group"] == pytest.approx(100 * front["accuracy"], abs=0.051)
    assert payload["extra"]["two_views"] == {GROUP: row["ours"]["front + side"]}
    assert payload["extra"]["front_only"] == {GROUP: row["ours"]["intra-group"]}
    side = payload["config"]["side_data"]
    assert both["views"] == ["front", "side"] and both["side_data"] == side
    assert "views" not in front  # the front-only model: as the intra-group recipe's
    entry = view_of(side)
    assert entry is not None and entry["azimuth_deg"] == 90 and entry["own_scale"] is True
    assert payload["config"]["view"] == "e12-own-a90" and payload["config"]["groups"] == [GROUP]
    assert 0 <= payload["extra"]["side_in_view"][GROUP] <= 1
    assert payload["notes"].startswith("Ours: ")
    assert render(payload) == (tmp_path / "results" / "stability_two_views.md").read_text()


def test_two_views_fingerprint_is_the_same_twice_for_both_models(tmp_path, load_recipe) -> None:
    first, second = (_run(load_recipe, tmp_path / str(k), "--groups", GROUP, "--fingerprint")
                     for k in range(2))
    assert outputs(first) == outputs(second)
    models = first["extra"]["fingerprint"]
    assert set(models) == {f"front/{GROUP}", f"front-side/{GROUP}"}
    assert models[f"front/{GROUP}"]["params_sha256"] != models[f"front-side/{GROUP}"]["params_sha256"]
    assert set(models[f"front/{GROUP}"]["p_stable"]) == set(models[f"front-side/{GROUP}"]["p_stable"])


def test_two_views_recipe_refuses_unknown_groups(load_recipe) -> None:
    with pytest.raises(SystemExit, match=r"^stability_two_views: error: unknown scene group\(s\) "
                                         r"4B-5D-Uni; choose from "):
        load_recipe("stability_two_views").main(["--groups", "4B-5D-Uni"])
