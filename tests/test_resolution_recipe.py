"""recipes/stability_resolution.py: one model per lever and group, at the sizes each lever names."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from PIL import Image


def _dirs(tmp_path: Path) -> list[str]:
    return ["--data-root", str(tmp_path / "data"), "--runs", str(tmp_path / "runs"),
            "--results", str(tmp_path / "results"), "--no-progress"]


def test_resolution_recipe_smoke_trains_each_lever_at_its_sizes(tmp_path, load_recipe) -> None:
    recipe = load_recipe("stability_resolution")
    assert recipe.main(["--scale", "smoke", "--groups", "4B-3D-Uni,4B-2D-Uni",
                        "--levers", "tables,render-x2-input-x2,epochs-x2", *_dirs(tmp_path)]) == 0
    data = json.loads((tmp_path / "results" / "stability_resolution.json").read_text())
    row3d, row2d = data["rows"]
    assert set(row3d["ours"]) == {"intra-group", "render 64, input 64, 1 ep",
                                  "render 32, input 32, 2 ep", "front-view ceiling", "majority"}
    assert row3d["paper"] == {"intra-group": 99.2} and row2d["ours"]["front-view ceiling"] is None
    runs = tmp_path / "runs" / "stability_resolution-smoke"
    wide = json.loads((runs / "render-x2-input-x2" / "4B-3D-Uni" / "config.json").read_text())
    assert wide["image_size"] == 64 and wide["epochs"] == 1
    image = Image.open(next((Path(wide["data"]) / "images").glob("4B-3D-Uni-*.png")))
    assert image.size == (64, 64)
    tables = json.loads((runs / "tables" / "4B-2D-Uni" / "config.json").read_text())
    assert tables["image_size"] == 32 and tables["data"] == data["config"]["data"]
    assert json.loads((runs / "epochs-x2" / "4B-2D-Uni" / "config.json").read_text())["epochs"] == 2


@pytest.mark.parametrize(("flag", "value", "message"), [
    ("--groups", "4B-5D-Uni", "stability_resolution: error: unknown scene group(s) 4B-5D-Uni; "),
    ("--levers", "tables,render-x3", "stability_resolution: error: unknown lever(s) render-x3; "
                                     "choose from tables, epochs-x2, "),
])
def test_resolution_recipe_refuses_unknown_groups_and_levers(flag, value, message, load_recipe) -> None:
    with pytest.raises(SystemExit, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        load_recipe("stability_resolution").main([flag, value])
