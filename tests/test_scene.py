"""Scene model: JSON round trip, geometry helpers, and every validation error's exact message."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from goalrl.scene import Block, Scene, penetration_depth

SIZE = (3.0, 1.0, 1.0)


def tower(rng: np.random.Generator, n: int = 4) -> Scene:
    """A column of ``n`` blocks with random x offsets and yaws (valid: blocks only touch)."""
    blocks = [
        Block((float(rng.uniform(-1, 1)), 0.0, 0.5 + k), SIZE, float(rng.uniform(-3, 3)))
        for k in range(n)
    ]
    return Scene(tuple(blocks), meta={"group": "test", "seed": 7})


def test_json_round_trip_is_exact(rng: np.random.Generator) -> None:
    scene = tower(rng)
    back = Scene.from_json(scene.to_json())
    assert back == scene
    assert back.meta == {"group": "test", "seed": 7}
    assert back.to_json() == scene.to_json()


def test_save_and_load_leave_no_temporary_files(tmp_path: Path, rng: np.random.Generator) -> None:
    scene = tower(rng)
    path = tmp_path / "sub" / "scene.json"
    scene.save(path)
    assert Scene.load(path) == scene
    assert [p.name for p in path.parent.iterdir()] == ["scene.json"]


def test_load_missing_file_names_it(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="^scene file not found: .*nope.json$"):
        Scene.load(tmp_path / "nope.json")


def test_yaw_defaults_to_zero_and_values_become_floats() -> None:
    b = Block.from_dict({"center": [0, 0, 1], "size": [3, 1, 1]})
    assert b == Block((0.0, 0.0, 1.0), (3.0, 1.0, 1.0), 0.0)
    assert isinstance(b.center[0], float)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ([], "a scene needs a 'blocks' list"),
        ({"blocks": {}}, "a scene needs a 'blocks' list"),
        ({"blocks": [], "schema_version": 2}, "unsupported scene schema_version 2 (expected 1)"),
        ({"blocks": [5]}, "block 0: a block must be an object with 'center' and 'size', got 5"),
        ({"blocks": [{"size": [1, 1, 1]}]}, "block 0: a block needs 'center' and 'size'"),
        ({"blocks": [{"center": [0, 0, 1], "size": [1, 1, 1], "colour": 1}]},
         "block 0: unknown block keys: ['colour']"),
        ({"blocks": [{"center": [0, 0], "size": [1, 1, 1]}]}, "block 0: center must be 3 numbers, got 2"),
        ({"blocks": [{"center": "abc", "size": [1, 1, 1]}]},
         "block 0: center must be 3 numbers, got 'abc'"),
        ({"blocks": [{"center": [0, 0, 1], "size": 4}]}, "block 0: size must be 3 numbers, got 4"),
    ],
)
def test_malformed_scene_dicts_raise_exact_errors(data: object, message: str) -> None:
    with pytest.raises(ValueError) as err:
        Scene.from_dict(data)  # type: ignore[arg-type]
    assert str(err.value) == message


def test_malformed_json_is_a_value_error() -> None:
    with pytest.raises(ValueError) as err:
        Scene.from_json("{not json")
    assert str(err.value) == (
        "malformed scene JSON: Expecting property name enclosed in double quotes: "
        "line 1 column 2 (char 1)"
    )


@pytest.mark.parametrize(
    ("blocks", "message"),
    [
        ([Block((0, 0, 0.5), (0, 1, 1))], "block 0: size must be positive, got (0.0, 1.0, 1.0)"),
        ([Block((0, 0, 0.5), SIZE), Block((5, 0, 0.5), (1, -1, 1))],
         "block 1: size must be positive, got (1.0, -1.0, 1.0)"),
        ([Block((0, 0, math.nan), SIZE)], "block 0: center, size and yaw must be finite numbers"),
        ([Block((0, 0, 0.5), (1, math.inf, 1))],
         "block 0: center, size and yaw must be finite numbers"),
        ([Block((0, 0, 0.4), SIZE)], "block 0: below the ground (bottom at z = -0.1 m)"),
        ([Block((0, 0, 0.5), SIZE), Block((2.5, 0, 0.5), SIZE)],
         "block 1 interpenetrates block 0 by 0.5 m (tolerance 0.001 m)"),
    ],
)
def test_validate_names_the_offending_block(blocks: list[Block], message: str) -> None:
    with pytest.raises(ValueError) as err:
        Scene(tuple(blocks)).validate()
    assert str(err.value) == message


def test_touching_and_slightly_overlapping_blocks_are_valid() -> None:
    touching = Scene((Block((0, 0, 0.5), SIZE), Block((0, 0, 1.5), SIZE), Block((3, 0, 0.5), SIZE)))
    assert touching.validate() is touching
    Scene((Block((0, 0, 0.5), SIZE), Block((0, 0, 1.4995), SIZE))).validate()


def test_penetration_depth_of_rotated_boxes() -> None:
    a = Block((0, 0, 0.5), SIZE)
    turned = Block((0, 1.9, 0.5), SIZE, yaw=math.pi / 2)  # spans y in [0.4, 3.4]
    assert penetration_depth(a, turned) == pytest.approx(0.1)
    assert penetration_depth(a, Block((0, 0, 1.5), SIZE)) == 0.0


def test_footprint_bounds_and_single_layer() -> None:
    b = Block((1, 2, 0.5), SIZE, yaw=math.pi / 2)
    np.testing.assert_allclose(b.footprint().min(axis=0), [0.5, 0.5])
    lo, hi = Scene((b,)).bounds()
    np.testing.assert_allclose(lo, [0.5, 0.5, 0.0])
    np.testing.assert_allclose(hi, [1.5, 3.5, 1.0])
    assert Scene((Block((0, 0, 0.5), SIZE), b)).is_single_layer() is False
    assert Scene((Block((0, 2, 0.5), SIZE), b)).is_single_layer() is True
    assert Scene((Block((0, 0, 0.5), SIZE, yaw=0.3),)).is_single_layer() is False


def test_mass_and_shapes() -> None:
    scene = Scene((Block((0, 0, 0.5), SIZE), Block((0, 0, 1.5), (1, 1, 2))))
    assert scene.blocks[0].mass == pytest.approx(1500.0)
    assert scene.centers.shape == scene.sizes.shape == (2, 3)
    assert Scene().centers.shape == (0, 3)
    assert json.loads(Scene().to_json())["blocks"] == []


def block_json(center: str, size: str = "[1, 1, 1]", extra: str = "") -> str:
    return f'{{"blocks": [{{"center": {center}, "size": {size}{extra}}}]}}'


BIG = "1" + "0" * 400  # a JSON integer no float holds


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (block_json('["1", 0, 0.5]'), "block 0: center must be 3 numbers, got ['1', 0, 0.5]"),
        (block_json("[0, 0, 0.5]", "[1, true, 1]"),
         "block 0: size must be 3 numbers, got [1, True, 1]"),
        (block_json("[0, 0, 0.5]", extra=', "yaw": "0.3"'),
         "block 0: yaw must be a number, got '0.3'"),
        (block_json("[0, 0, 0.5]", extra=', "yaw": null'),
         "block 0: yaw must be a number, got None"),
        (block_json("[0, 0, NaN]"), "block 0: center, size and yaw must be finite numbers"),
        (block_json("[0, 0, 0.5]", "[1, Infinity, 1]"),
         "block 0: center, size and yaw must be finite numbers"),
        (block_json("[0, 0, 0.5]", "[1, 1e999, 1]"),
         "block 0: center, size and yaw must be finite numbers"),
        (block_json("[0, 0, 0.5]", extra=f', "yaw": {BIG}'),
         "block 0: int too large to convert to float"),
        (block_json(f"[0, 0, {BIG}]"),
         f"block 0: center must be 3 numbers, got [0, 0, {BIG[:70]}..."),
        (block_json("[0, 0, 0.5]", "[1, 0, 1]"),
         "block 0: size must be positive, got (1.0, 0.0, 1.0)"),
        (block_json("[0, 0, 0.5]", "[1, -1, 1]"),
         "block 0: size must be positive, got (1.0, -1.0, 1.0)"),
        (block_json("[0, 0, 0.25]"), "block 0: below the ground (bottom at z = -0.25 m)"),
        ('{"blocks": [{"center": [0, 0, 0.5], "size": [3, 1, 1]}, '
         '{"center": [2.5, 0, 0.5], "size": [3, 1, 1]}]}',
         "block 1 interpenetrates block 0 by 0.5 m (tolerance 0.001 m)"),
        ('{"blocks": [], "meta": [1, 2]}', "a scene's 'meta' must be an object, got list"),
        ('{"blocks": [' + ", ".join(["{}"] * 1001) + "]}",
         "a scene holds at most 1000 blocks, got 1001"),
        ("[" * 100_000, "malformed scene JSON: nested too deeply"),
    ],
)
def test_from_json_validates_at_load_time(text: str, message: str) -> None:
    with pytest.raises(ValueError) as err:
        Scene.from_json(text)
    assert str(err.value) == message


def test_load_names_the_file_the_block_and_the_problem(tmp_path: Path) -> None:
    path = tmp_path / "scene.json"
    path.write_text('{"blocks": [{"center": [0, 0, 0.5], "size": [3, 1, 1]}, '
                    '{"center": [0, 0, 1.5], "size": [3, 1, 1]}, '
                    '{"center": [0.5, 0, 1.5], "size": [1, 1, 1]}]}')
    with pytest.raises(ValueError) as err:
        Scene.load(path)
    assert str(err.value) == f"{path}: block 2 interpenetrates block 1 by 1 m (tolerance 0.001 m)"
    path.write_bytes(b"\xff\xfe not text")
    with pytest.raises(ValueError, match=f"^{path}: 'utf-8' codec can't decode byte 0xff"):
        Scene.load(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match=f"^{path}: malformed scene JSON: Expecting property"):
        Scene.load(path)


def test_a_large_valid_scene_loads(tmp_path: Path) -> None:
    """1000 blocks in a row, 1 m apart: every pair is checked, far ones by a cheap early out."""
    row = Scene(tuple(Block((4.0 * k, 0.0, 0.5), SIZE) for k in range(1000)))
    row.save(tmp_path / "row.json")
    assert Scene.load(tmp_path / "row.json") == row
    touching = Scene(tuple(Block((3.0 * k, 0.0, 0.5), SIZE) for k in range(50)))
    assert Scene.from_json(touching.to_json()) == touching


def test_penetration_depth_is_zero_for_boxes_far_apart() -> None:
    a = Block((0, 0, 0.5), SIZE)
    assert penetration_depth(a, Block((3.17, 0, 0.5), SIZE, yaw=0.7)) == 0.0
    assert penetration_depth(a, Block((1.5, 0, 0.5), SIZE, yaw=math.pi / 2)) == pytest.approx(0.5)
