"""Views of a finished dataset (goalrl.towers.views): same scenes and labels, another camera."""

from __future__ import annotations

import json
import math
import re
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
    """A fixed-camera dataset: ``View()`` is its camera."""
    root = tmp_path_factory.mktemp("views") / "src"
    generate(root, GenerateConfig(groups=GROUPS, per_group=2, image_size=SIZE, seed=3,
                                  camera="fixed"), workers=1, progress=False)
    return root


@pytest.fixture(scope="module")
def grouped(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A group-camera dataset (the default of new datasets): one scale per group."""
    root = tmp_path_factory.mktemp("views") / "grouped"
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
    assert set(meta["view"]) == {"elevation_deg", "window_m", "fov_deg", "image_size", "distance_m",
                                 "source", "source_index_sha256"}  # as before the side view
    assert meta["view"]["fov_deg"] == round(View(30, 16.0).fov_deg, 6)
    assert cli_main(["data", "view", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2
    assert capsys.readouterr().err.startswith("goalrl: error: ")


def _towers(tmp_path: Path, like: Path, scenes: dict[str, list[dict]], scale: bool = True) -> Path:
    """A dataset of hand-built ``scenes`` (id -> blocks) in group 4B-3D-Uni of ``like``, each row
    at that group's scale in ``like`` (none: ``scale=False``, as a fit-camera dataset)."""
    root = tmp_path / "hand"
    (root / "images").mkdir(parents=True)
    for name in (layout.METADATA_NAME, layout.SUMMARY_NAME):
        (root / name).write_bytes((like / name).read_bytes())
    ppm = next(r["pixels_per_metre"] for r in layout.read_index(like) if r["group"] == "4B-3D-Uni")
    rows = [{"file_name": f"{i}.png", "id": i, "group": "4B-3D-Uni", "split": "test",
             "stable": True, "blocks": blocks, **({"pixels_per_metre": ppm} if scale else {})}
            for i, blocks in scenes.items()]
    layout.write_index(root, rows)
    return root


def _two_blocks(dx: float = 0.0, dy: float = 0.0) -> list[dict]:
    """A 3 x 1 x 1 m block (long side along x) with another on it, moved ``dx``, ``dy`` m."""
    return [{"center": [0.0, 0.0, 0.5], "size": [3.0, 1.0, 1.0], "yaw": 0.0},
            {"center": [dx, dy, 1.5], "size": [3.0, 1.0, 1.0], "yaw": 0.0}]


def _cubes() -> list[dict]:
    """Two 1 m cubes, one on the other: the same from the front and the side."""
    return [{"center": [0.0, 0.0, z], "size": [1.0, 1.0, 1.0], "yaw": 0.0} for z in (0.5, 1.5)]


def _lean(mask_png: Path) -> float:
    """Columns (px) from the centre of the mask's lowest fifth of rows to its highest fifth's
    (right: > 0): the lower block's bottom, the upper block's top."""
    mask = np.asarray(Image.open(mask_png)) > 0
    rows = np.nonzero(mask.any(axis=1))[0]
    fifth = max(1, len(rows) // 5)
    top, bottom = mask[rows[:fifth]], mask[rows[-fifth:]]
    return float(np.nonzero(top)[1].mean() - np.nonzero(bottom)[1].mean())


def test_the_side_view_shows_a_move_in_depth_and_the_front_view_one_across(grouped, tmp_path) -> None:
    src = _towers(tmp_path, grouped, {"straight": _two_blocks(), "deep": _two_blocks(dy=0.8),
                                      "across": _two_blocks(dx=0.8), "cubes": _cubes()})
    size = 128
    front, side = tmp_path / "front", tmp_path / "side"
    render_view(src, front, View(own_scale=True), size, progress=False)
    render_view(src, side, View.side(), size, progress=False)
    ppm = layout.read_index(side)[0]["pixels_per_metre"]
    assert ppm == layout.read_index(front)[0]["pixels_per_metre"] > 10  # one scale in both
    lean = {(v, i): _lean(root / "masks" / f"{i}.png")
            for v, root in (("front", front), ("side", side)) for i in ("straight", "deep", "across")}
    assert abs(lean["front", "straight"]) < 0.5 and abs(lean["side", "straight"]) < 0.5
    assert abs(lean["front", "deep"]) < 0.5  # the front camera cannot see a move in depth
    assert lean["side", "deep"] == pytest.approx(0.8 * ppm, abs=1.0)  # image right = +y
    assert lean["front", "across"] == pytest.approx(0.8 * ppm, abs=1.0)  # image right = +x
    assert abs(lean["side", "across"]) < 0.5
    # the same scale and elevation: a tower as deep as it is wide looks the same size in both
    spans = [[(lambda on: (on[0], on[-1]))(np.nonzero((np.asarray(
        Image.open(root / "masks" / "cubes.png")) > 0).any(axis=axis))[0]) for axis in (1, 0)]
        for root in (front, side)]
    assert np.abs(np.subtract(spans[0], spans[1])).max() <= 1  # rows and columns, px
    e = math.radians(render.ELEVATION_DEG)  # 2 m of front faces and 1 m of top face, at ppm
    assert spans[0][0][1] - spans[0][0][0] + 1 == pytest.approx(ppm * (2 * math.cos(e) + math.sin(e)),
                                                                abs=1.5)


def test_own_scale_at_the_front_redraws_a_group_camera_dataset_byte_for_byte(grouped, tmp_path) -> None:
    out = tmp_path / "own"
    assert render_view(grouped, out, View(own_scale=True), SIZE, progress=False) == 4
    assert _pngs(out, "images") == _pngs(grouped, "images")
    assert _pngs(out, "masks") == _pngs(grouped, "masks")
    assert ([r["pixels_per_metre"] for r in layout.read_index(out)]
            == [r["pixels_per_metre"] for r in layout.read_index(grouped)])


def test_own_scale_keeps_each_rows_scale_at_another_image_size(grouped, tmp_path) -> None:
    out = tmp_path / "side"
    render_view(grouped, out, View.side(), 2 * SIZE, progress=False)
    src, rows = layout.read_index(grouped), layout.read_index(out)
    assert len({r["pixels_per_metre"] for r in src}) == 2  # one scale per group
    assert [r["pixels_per_metre"] for r in rows] == pytest.approx(
        [2 * r["pixels_per_metre"] for r in src], abs=2e-6)
    assert [r["stable"] for r in rows] == [r["stable"] for r in src]
    entry = view_of(out)
    assert entry is not None and entry["azimuth_deg"] == 90 and entry["own_scale"] is True
    assert entry["image_size"] == 2 * SIZE and View.side().name == "e12-own-a90"
    again = tmp_path / "side-of-side"  # a view's rows hold its scale at its own size
    render_view(out, again, View(own_scale=True), SIZE, progress=False)
    assert [r["pixels_per_metre"] for r in layout.read_index(again)] == pytest.approx(
        [r["pixels_per_metre"] for r in src], abs=2e-6)


def test_the_side_view_names_and_errors(grouped, tmp_path) -> None:
    assert View.from_name("e12-own-a90") == View.side() == View(12, None, 90.0, True)
    assert View.from_name("e30-w16m-a270") == View(30, 16.0, 270.0)
    assert View.from_name("e12-full").name == "e12-full" and View(azimuth_deg=90).name == "e12-full-a90"
    with pytest.raises(ValueError, match=r"^azimuth must be in \[0, 360\) degrees \(0 the front, 90 "
                                         r"the side\), got 360$"):
        View(azimuth_deg=360)
    with pytest.raises(ValueError, match=r"^a view has one scale: a window \(--window\) or the "
                                         r"source rows' own \(--own-scale\), not both$"):
        View(window_m=16.0, own_scale=True)
    bare = _towers(tmp_path, grouped, {"straight": _two_blocks()}, scale=False)
    message = (f"{bare}: --own-scale needs each row's pixels_per_metre, and scene straight has none "
               "(a dataset of the fit camera, or made before scales were recorded)")
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        render_view(bare, tmp_path / "no", View.side(), SIZE, progress=False)
    assert not (tmp_path / "no").exists()  # refused before anything is written


def test_cli_draws_the_side_view(grouped, tmp_path, capsys) -> None:
    out = tmp_path / "cli-side"
    assert cli_main(["data", "view", str(grouped), "--out", str(out), "--azimuth", "90",
                     "--own-scale", "--image-size", str(SIZE), "--no-progress"]) == 0
    assert capsys.readouterr().out == f"{out}: 4 scenes drawn from view e12-own-a90 at {SIZE} px\n"
    assert json.loads((out / "metadata.json").read_text())["view"]["azimuth_deg"] == 90.0
    assert cli_main(["data", "view", str(grouped), "--out", str(tmp_path / "x"), "--window", "16",
                     "--own-scale"]) == 2
    assert capsys.readouterr().err.startswith("goalrl: error: a view has one scale: ")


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
