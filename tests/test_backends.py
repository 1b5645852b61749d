"""Stability backends: known answers on hand-built scenes, determinism, isolation, exact errors."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest

from goalrl.backends import Backend, available_backends, make_backend
from goalrl.backends.grid import analytic_stable, clearly_stable, support_margin
from goalrl.backends.pybullet3d import load_scene
from goalrl.backends.pymunk2d import NOT_SINGLE_LAYER
from goalrl.scene import Block, Scene

NAMES = ["grid", "pymunk", "pybullet", "mujoco"]
SIZE = (3.0, 1.0, 1.0)  # the paper's 1 x 1 x 3 block, long side along x
CUBE = (1.0, 1.0, 1.0)


def column(n: int) -> Scene:
    return Scene(tuple(Block((0, 0, 0.5 + k), SIZE) for k in range(n)))


def overhang(fraction: float) -> Scene:
    """Two blocks; the top one's centre is ``fraction`` of its length past the bottom one's edge."""
    return Scene((Block((0, 0, 0.5), SIZE), Block((1.5 + 3 * fraction, 0, 1.5), SIZE)))


def stepped(fraction: float) -> Scene:
    """Three blocks stepped out over a base; their combined centre is ``fraction`` past its edge.

    Each upper block alone sits well inside its own support: only the carried load decides.
    """
    step = (1.5 + 3 * fraction) / 2
    return Scene((Block((0, 0, 0.5), SIZE), *(Block((k * step, 0, 0.5 + k), SIZE) for k in (1, 2, 3))))


def bridge(plank_x: float) -> Scene:
    """A plank over a 1 m wide pillar at x = -1 and a 0.4 m wide one at x = 0.2."""
    pillars = (Block((-1.0, 0, 0.5), CUBE), Block((0.2, 0, 0.5), (0.4, 1, 1)))
    return Scene((*pillars, Block((plank_x, 0, 1.5), SIZE)))


KNOWN = {
    "one block": (Scene((Block((0, 0, 0.5), SIZE),)), True),
    "centred column": (column(4), True),
    "top block past its edge": (overhang(0.13), False),
    "top block 3% inside its edge": (overhang(-0.03), True),
    "top block 3% outside its edge": (overhang(0.03), False),
    "carried load 3% inside the base edge": (stepped(-0.03), True),
    "carried load 3% outside the base edge": (stepped(0.03), False),
    "bridge": (bridge(-0.4), True),
    "bridge loaded past its supports": (bridge(0.75), False),
    "floating block": (Scene((Block((0, 0, 1.5), SIZE),)), False),
}


@pytest.fixture(scope="module", params=NAMES)
def backend(request: pytest.FixtureRequest) -> Iterator[Backend]:
    """One object per backend, shared by every test: this also checks reuse across scenes."""
    b = make_backend(request.param)
    yield b
    b.close()


@pytest.mark.parametrize("case", sorted(KNOWN))
def test_known_answers(backend: Backend, case: str) -> None:
    scene, stable = KNOWN[case]
    r = backend.check_stability(scene)
    assert r.stable is stable
    assert r.displacements.shape == (len(scene),)
    if backend.name != "grid":
        assert (r.max_displacement > r.tau) is not stable


@pytest.mark.parametrize("case", ["top block 3% outside its edge", "top block 3% inside its edge"])
def test_early_exit_gives_the_full_run_label(backend: Backend, case: str) -> None:
    scene, stable = KNOWN[case]
    full = backend.check_stability(scene, early_exit=False)
    fast = backend.check_stability(scene)
    assert full.stable is fast.stable is stable
    if backend.name != "grid":
        assert full.stop_reason == "full_run" and full.steps == 2000
        assert fast.stop_reason == ("at_rest" if stable else "moved") and fast.steps < 2000


def test_empty_scene_is_stable(backend: Backend) -> None:
    r = backend.check_stability(Scene())
    assert (r.stable, r.max_displacement, r.steps, r.stop_reason) == (True, 0.0, 0, "empty")
    assert r.displacements.shape == (0,)


def test_same_scene_twice_gives_identical_displacements(backend: Backend) -> None:
    a = backend.check_stability(overhang(0.13), early_exit=False)
    b = backend.check_stability(overhang(0.13), early_exit=False)
    np.testing.assert_array_equal(a.displacements, b.displacements)


def test_successive_scenes_do_not_interfere(backend: Backend) -> None:
    alone = make_backend(backend.name).check_stability(column(3))
    backend.check_stability(overhang(0.13))
    backend.check_stability(bridge(-0.4))
    after = backend.check_stability(column(3))
    np.testing.assert_array_equal(alone.displacements, after.displacements)
    assert alone.steps == after.steps


def test_default_tau_is_a_tenth_of_the_smallest_block_dimension(backend: Backend) -> None:
    assert backend.check_stability(column(2)).tau == pytest.approx(0.1)
    assert backend.check_stability(bridge(-0.4)).tau == pytest.approx(0.04)
    assert backend.check_stability(column(2), tau=0.5).tau == 0.5


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"seconds": 0.0}, "seconds must be positive, got 0.0"),
        ({"hz": 0}, "hz must be a positive integer, got 0"),
        ({"hz": 10.5}, "hz must be a positive integer, got 10.5"),
        ({"tau": -1.0}, "tau must be positive, got -1.0"),
    ],
)
def test_bad_run_arguments(backend: Backend, kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError) as err:
        backend.check_stability(column(1), **kwargs)
    assert str(err.value) == message


def test_overlapping_scene_is_rejected(backend: Backend) -> None:
    scene = Scene((Block((0, 0, 0.5), SIZE), Block((2.5, 0, 0.5), SIZE)))
    with pytest.raises(ValueError) as err:
        backend.check_stability(scene)
    assert str(err.value) == "block 1 interpenetrates block 0 by 0.5 m (tolerance 0.001 m)"


def test_unknown_backend_lists_the_choices() -> None:
    assert available_backends() == ["grid", "mujoco", "pybullet", "pymunk"]
    with pytest.raises(ValueError) as err:
        make_backend("bullet")
    assert str(err.value) == "unknown backend 'bullet'; choose one of grid, mujoco, pybullet, pymunk"


def test_pymunk_refuses_3d_scenes() -> None:
    scene = Scene((Block((0, 0, 0.5), SIZE), Block((0, 0.3, 1.5), SIZE)))
    with pytest.raises(ValueError) as err:
        make_backend("pymunk").check_stability(scene)
    assert str(err.value) == NOT_SINGLE_LAYER
    assert NOT_SINGLE_LAYER.startswith("the pymunk backend simulates single-layer scenes only")


def test_grid_refuses_rotated_blocks() -> None:
    scene = Scene((Block((0, 0, 0.5), SIZE, yaw=0.3),))
    with pytest.raises(ValueError) as err:
        make_backend("grid").check_stability(scene)
    assert str(err.value) == (
        "the grid backend needs axis-aligned blocks (yaw a multiple of 90 degrees); "
        "block 0 has yaw 0.3 rad"
    )


def test_closed_pybullet_backend_says_so() -> None:
    b = make_backend("pybullet")
    b.close()
    b.close()
    with pytest.raises(ValueError, match="^this pybullet backend is closed$"):
        b.check_stability(column(1))


@pytest.mark.parametrize(
    ("scene", "rule", "failing"),
    [
        (column(4), "support", ()),
        (overhang(0.13), "support", (1,)),
        (bridge(-0.4), "split", ()),
        (bridge(0.75), "lp", ()),
        (KNOWN["floating block"][0], "floating", (0,)),
    ],
)
def test_grid_says_which_rule_decided(scene: Scene, rule: str, failing: tuple[int, ...]) -> None:
    assert analytic_stable(scene)[1:] == (rule, failing)


def three_d_cases() -> dict[str, tuple[Scene, bool]]:
    turned = math.pi / 2
    pillars = (Block((0, -1, 0.5), CUBE), Block((0, 1, 0.5), CUBE))
    return {
        "crossed top block": (Scene((column(1).blocks[0], Block((0, 0, 1.5), SIZE, turned))), True),
        "turned plank over two pillars": (Scene((*pillars, Block((0, 0, 1.5), SIZE, turned))), True),
        "plank past the pillars": (Scene((*pillars, Block((0, 1.9, 1.5), SIZE, turned))), False),
        "plank loaded past two pillars": (Scene((
            Block((0, -1, 0.5), CUBE), Block((0, 0.2, 0.5), (1, 0.4, 1)),
            Block((0, 0.75, 1.5), SIZE, turned))), False),
        "top block off its support in depth": (
            Scene((column(1).blocks[0], Block((0, 0.7, 1.5), SIZE))), False),
    }


@pytest.mark.parametrize("name", ["grid", "pybullet", "mujoco"])
@pytest.mark.parametrize("case", sorted(three_d_cases()))
def test_3d_known_answers(name: str, case: str) -> None:
    scene, stable = three_d_cases()[case]
    assert make_backend(name).check_stability(scene).stable is stable


@pytest.mark.parametrize("case", ["turned plank over two pillars", "plank loaded past two pillars"])
def test_3d_bridges_go_to_the_lp(case: str) -> None:
    assert analytic_stable(three_d_cases()[case][0])[1] == "lp"


def test_load_scene_builds_ground_and_boxes_in_block_order() -> None:
    client = p.connect(p.DIRECT)
    try:
        scene = bridge(-0.4)
        ids = load_scene(client, scene, visual=False)
        assert len(ids) == 3 and p.getNumBodies(physicsClientId=client) == 4
        for body, block in zip(ids, scene.blocks, strict=True):
            pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=client)
            np.testing.assert_allclose(pos, block.center)
            assert p.getDynamicsInfo(body, -1, physicsClientId=client)[0] == pytest.approx(block.mass)
    finally:
        p.disconnect(client)


@pytest.mark.parametrize("name", ["pymunk", "pybullet", "mujoco"])
def test_final_poses_come_back(name: str) -> None:
    stands = make_backend(name).check_stability(column(3))
    assert stands.extra["final_centers"].shape == (3, 3)
    np.testing.assert_allclose(stands.extra["final_quaternions"], [[0, 0, 0, 1]] * 3, atol=1e-3)
    falls = make_backend(name).check_stability(overhang(0.13), early_exit=False)
    q = falls.extra["final_quaternions"][1]
    assert np.linalg.norm(q) == pytest.approx(1.0)
    assert q[1] > 0.1  # tipping towards +x is a positive rotation about +y, in both engines
    assert falls.extra["final_centers"][1, 0] > 1.9  # the top block slid or tipped towards +x


def test_pybullet_client_holds_only_the_current_scene() -> None:
    b = make_backend("pybullet")
    for scene in (column(4), overhang(0.13), Scene()):
        b.check_stability(scene)
    b.check_stability(column(2))
    assert p.getNumBodies(physicsClientId=b.client) == 3  # ground + 2 blocks
    b.close()


def test_support_margin_measures_the_knife_edge() -> None:
    assert support_margin(overhang(-0.03)) == pytest.approx(0.09)
    assert support_margin(overhang(0.13)) == pytest.approx(-0.39)
    assert support_margin(stepped(0.03)) == pytest.approx(-0.09)
    assert support_margin(bridge(-0.4)) is None
    assert support_margin(Scene()) is None



@pytest.mark.parametrize("scene, clear", [
    (column(4), True),
    (overhang(-0.04), True),  # 0.12 m inside its edge: past the clear margin of 0.1
    (overhang(-0.03), False),  # 0.09 m inside: close to the knife edge, simulate it
    (overhang(0.13), False),  # falls: never called without simulating
    (bridge(-0.4), False),  # two supports: not a tree
    (Scene(), True),
])
def test_clearly_stable_only_far_from_a_knife_edge(scene: Scene, clear: bool) -> None:
    assert clearly_stable(scene) is clear
    if clear and len(scene):  # where statics decide, pybullet agrees
        assert make_backend("pybullet").check_stability(scene).stable


def test_clearly_stable_ignores_side_contacts_and_scales_with_the_blocks() -> None:
    """A side contact can only add support; the margin is in smallest block dimensions."""
    pair = (Block((0, 0, 1.0), (1.0, 1.0, 2.0)), Block((1.0, 0, 0.5), CUBE))
    on_top = Block((0.0, 0, 2.5), SIZE)
    assert clearly_stable(Scene((*pair, on_top)))
    half = Scene(tuple(Block(tuple(c / 2 for c in b.center), tuple(d / 2 for d in b.size))
                       for b in overhang(-0.04).blocks))
    assert support_margin(half) == pytest.approx(0.06) and clearly_stable(half)
