"""Views of a finished dataset (goalrl.towers.views): same scenes and labels, another camera."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from goalrl.cli import main as cli_main
from goalrl.towers import layout, render
from goalrl.towers.views import View, render_view, view_of
from goalrl.towers.writer import GenerateConfig, generate

GROUPS = ("4B-3D-Uni", "4B-2D-Uni")
SIZE = 64


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("views") / "src"
    generate(root, GenerateConfig(groups=GROUPS, per_group=2, image_size=SIZE, seed=3), workers=1,
             progress=False)
    return root


def _pngs(root: Path, folder: str) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((root / folder).glob("*.png"))}


def test_the_default_view_redraws_the_generators_images_byte_for_byte(source, tmp_path) -> None:
    out = tmp_path / "same"
    assert render_view(source, out, View(), SIZE, progress=False) == 4
    assert _pngs(out, "images") == _pngs(source, "images")
    assert _pngs(out, "masks") == _pngs(source, "masks")
    assert not (out / "after").exists()  # no final poses in the source: no after frames


def test_a_window_keeps_labels_and_split_and_sets_one_scale(source, tmp_path) -> None:
    out = tmp_path / "w16"
    render_view(source, out, View(elevation_deg=30, window_m=16.0), SIZE, progress=False)
    src_rows, rows = layout.read_index(source), layout.read_index(out)
    keys = ("id", "group", "split", "stable", "blocks")
    assert [{k: r[k] for k in keys} for r in rows] == [{k: r[k] for k in keys} for r in src_rows]
    assert {r["pixels_per_metre"] for r in rows} == {SIZE / 16.0}
    assert all(r["in_view"] for r in rows)  # a 4-block tower is well under 16 m
    entry = view_of(out)
    assert entry is not None and entry["elevation_deg"] == 30 and entry["window_m"] == 16.0
    assert view_of(source) is None


def test_a_window_magnifies_the_tower_by_the_ratio_of_the_fields_of_view(source, tmp_path) -> None:
    full, near = tmp_path / "full", tmp_path / "near"
    render_view(source, full, View(), 256, progress=False)
    render_view(source, near, View(window_m=16.0), 256, progress=False)
    scale = math.tan(math.radians(render.FOV_DEG) / 2) * render.FIXED_DISTANCE * 2 / 16.0
    area = [sum(np.count_nonzero(np.asarray(Image.open(r / "masks" / name)))
                for name in _pngs(full, "masks")) for r in (full, near)]
    assert area[1] / area[0] == pytest.approx(scale**2, rel=0.1)  # 2.36x across, 5.6x the area


def test_same_inputs_same_bytes_with_two_workers_and_a_finished_view_is_kept(source, tmp_path) -> None:
    one, two = tmp_path / "one", tmp_path / "two"
    render_view(source, one, View(50, 12.0), SIZE, workers=1, progress=False)
    render_view(source, two, View(50, 12.0), SIZE, workers=2, progress=False)
    assert layout.dataset_digest(one) == layout.dataset_digest(two)
    stamp = (one / "images" / "metadata.jsonl").stat().st_mtime_ns
    assert render_view(source, one, View(50, 12.0), SIZE, progress=False) == 4
    assert (one / "images" / "metadata.jsonl").stat().st_mtime_ns == stamp


def test_bad_views_and_folders_are_one_clear_error(source, tmp_path) -> None:
    with pytest.raises(ValueError, match=r"^elevation must be in \[0, 90\) degrees, got 90$"):
        View(elevation_deg=90)
    with pytest.raises(ValueError, match=r"^window must be a positive number of metres, got 0$"):
        View(window_m=0)
    with pytest.raises(ValueError, match=r"a view name is .* got 'e30-16m'$"):
        View.from_name("e30-16m")
    assert View.from_name("e7.5-w20m") == View(7.5, 20.0) and View.from_name("e12-full") == View()
    done = tmp_path / "done"
    render_view(source, done, View(), SIZE, progress=False)
    with pytest.raises(ValueError, match="holds another view or dataset; choose a new --out$"):
        render_view(source, done, View(30), SIZE, progress=False)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "x.txt").write_text("x")
    with pytest.raises(ValueError, match="busy exists and is not an empty folder$"):
        render_view(source, tmp_path / "busy", View(), SIZE, progress=False)


def test_cli_draws_a_view_and_refuses_a_missing_source(source, tmp_path, capsys) -> None:
    out = tmp_path / "cli"
    assert cli_main(["data", "view", str(source), "--out", str(out), "--elevation", "30",
                     "--window", "16", "--image-size", str(SIZE), "--no-progress"]) == 0
    assert capsys.readouterr().out == f"{out}: 4 scenes drawn from view e30-w16m at {SIZE} px\n"
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["view"]["elevation_deg"] == 30.0
    assert meta["view"]["fov_deg"] == round(View(30, 16.0).fov_deg, 6)
    assert cli_main(["data", "view", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.startswith("goalrl: error: ")


def test_views_recipe_smoke_tabulates_every_view_beside_the_paper(tmp_path, load_recipe) -> None:
    recipe = load_recipe("stability_views")
    dirs = ["--data-root", str(tmp_path / "data"), "--runs", str(tmp_path / "runs"),
            "--results", str(tmp_path / "results"), "--no-progress"]
    assert recipe.main(["--scale", "smoke", "--groups", "4B-3D-Uni,4B-2D-Uni",
                        "--views", "e12-full,e30-w16m", *dirs]) == 0
    data = json.loads((tmp_path / "results" / "stability_views.json").read_text())
    (row3d, row2d) = data["rows"]
    assert set(row3d["ours"]) == {"intra-group", "e30-w16m", "front-view ceiling", "majority"}
    assert row3d["paper"] == {"intra-group": 99.2} and row2d["ours"]["front-view ceiling"] is None
    assert set(data["extra"]["in_view"]) == {"e12-full", "e30-w16m"}
    assert data["config"]["views"] == ["e12-full", "e30-w16m"]


@pytest.mark.parametrize(("flag", "value", "message"), [
    ("--groups", "4B-5D-Uni", "stability_views: error: unknown scene group(s) 4B-5D-Uni; choose from "),
    ("--views", "e30", "stability_views: error: a view name is e<elevation deg>-full or "),
])
def test_views_recipe_refuses_unknown_groups_and_views(flag, value, message, load_recipe) -> None:
    with pytest.raises(SystemExit, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        load_recipe("stability_views").main([flag, value])
