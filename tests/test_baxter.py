"""Baxter in pybullet: loading, IK accuracy, and scripted target-stacking episodes under physics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from goalrl.robot.recording import read_robot_recording, record_robot
from goalrl.robot.sim import RIGHT_ARM, BaxterSim
from goalrl.robot.stacking import (
    BlockPlan,
    StackingLayout,
    execute_stacking_episode,
    flip_row,
    layout_for_grid,
    path_from_moves,
    plan_from_env,
    plan_from_masks,
)

IK_TOLERANCE = 0.002  # m: controlled end-effector error after a move (measured ~0.5 mm)
KINEMATIC_TOLERANCE = 1e-4  # m: IK solution error before control (measured ~0.01 mm)
LAYOUT = StackingLayout()


@pytest.fixture(scope="module")
def sim():
    s = BaxterSim()
    yield s
    s.close()


def test_baxter_loads_with_named_joints(sim):
    assert len(sim.joints) == 56
    assert "right_gripper" in sim.links
    assert set(RIGHT_ARM) <= set(sim.joint_positions())


def _grid_corners() -> list[tuple[float, float, float]]:
    x = LAYOUT.columns * LAYOUT.cell / 2
    top = LAYOUT.rows * LAYOUT.cell
    return [(-x, 0.0, LAYOUT.cell), (x, 0.0, LAYOUT.cell), (-x, 0.0, top), (x, 0.0, top),
            (0.0, 0.0, top / 2)]


@pytest.mark.parametrize("xyz", _grid_corners())
def test_ik_reaches_the_corners_of_the_grid(sim, xyz):
    assert sim.ik.error(xyz) < KINEMATIC_TOLERANCE
    assert sim.reach(xyz) < IK_TOLERANCE
    z_axis = Rotation.from_quat(sim.ee_orientation()).apply((0.0, 0.0, 1.0))
    assert z_axis[2] < -0.999  # the gripper points down


def test_frame_grabber_sees_the_robot(sim):
    frame = sim.grab_frame(64, 48)
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
    assert frame.std() > 10


def test_path_from_moves_and_bad_paths():
    assert path_from_moves((3, 4), ["left", "down", "right"]) == ((3, 4), (2, 4), (2, 3), (3, 3))
    with pytest.raises(ValueError, match="unknown move"):
        path_from_moves((0, 0), ["up"])
    with pytest.raises(ValueError, match="leaves the"):
        LAYOUT.check("lying", (11, 0))


def test_bad_plan_is_refused_before_anything_moves(sim):
    with pytest.raises(ValueError, match="not a left, right or down move"):
        execute_stacking_episode(sim, [BlockPlan("lying", ((5, 3), (5, 4)))])


def test_two_lying_blocks_stacked_centred_are_built_and_stand(tmp_path):
    with BaxterSim() as s:
        plans = [BlockPlan("lying", path_from_moves((3, 3), ["right"] * 2 + ["down"] * 3)),
                 BlockPlan("lying", path_from_moves((7, 3), ["left"] * 2 + ["down"] * 2))]
        r = execute_stacking_episode(s, plans, frame_every=4)
    np.testing.assert_allclose(r.intended.centers[:, 2], [0.015, 0.045])
    assert r.built and r.stable, (r.errors, r.settle)
    assert r.errors.max() < r.tau
    assert [lg.event for lg in r.logs].count("release") == 2
    assert all(set(RIGHT_ARM) <= set(lg.joints) for lg in r.logs)
    assert any(lg.frame is not None for lg in r.logs)
    counts = record_robot(tmp_path / "ep.rrd", [r.logs], [r.intended.sizes / 2])
    rows = read_robot_recording(tmp_path / "ep.rrd")
    assert rows["robot/joints/right_s0"] == counts["steps"] == len(r.logs)
    assert rows["robot/camera"] == counts["frames"] > 0


def test_side_by_side_blocks_keep_the_side_gap_and_stand():
    """Two standing blocks in neighbouring columns: both reach the table, neither is pushed, and
    the gap between them stays SIDE_GAP. Flush (side_gap=0), the second block pushes the first
    0.9 mm (measured), which fails the 0.2 mm bound."""
    with BaxterSim() as s:
        plans = [BlockPlan("standing", path_from_moves((6, 4), ["down"] * 4)),
                 BlockPlan("standing", path_from_moves((8, 4), ["left", "down", "down", "down",
                                                               "down"]))]
        r = execute_stacking_episode(s, plans)
    assert r.built and r.stable, (r.errors, r.settle)
    on_table = LAYOUT.block("standing", (6, 0)).center[2]
    np.testing.assert_allclose(r.placed[:, 2], [on_table, on_table], atol=1e-3)
    assert r.errors.max() < 2e-4, r.errors
    gap = (r.final[1, 0] - r.final[0, 0]) - (LAYOUT.cell - LAYOUT.side_gap)
    assert gap == pytest.approx(LAYOUT.side_gap, abs=2e-4)


def test_overhanging_block_is_placed_but_falls():
    with BaxterSim() as s:
        plans = [BlockPlan("lying", path_from_moves((2, 2), ["down"] * 2)),
                 BlockPlan("lying", path_from_moves((6, 2), ["down"]))]  # 4 of 5 cells overhang
        r = execute_stacking_episode(s, plans)
    assert not r.stable and not r.built
    assert r.settle[1] > r.tau and r.settle[0] < r.tau


def test_env_positions_convert_to_the_same_blocks():
    from goalrl.envs.blocks import LYING, STANDING, scene_of

    grid = (8, 12)
    layout = layout_for_grid(grid)
    for orient, row, col in ((LYING, 7, 3), (STANDING, 2, 6), (LYING, 0, 0)):
        plan = plan_from_env(orient, [(row - 1, col), (row, col)], grid)
        ours = layout.block(plan.orientation, plan.path[-1])
        theirs = scene_of([(orient, row, col)], grid, cell=layout.cell).blocks[0]
        np.testing.assert_allclose(ours.center, theirs.center, atol=1e-12)
        gap = np.array([layout.side_gap, 0.0, 0.0])
        np.testing.assert_allclose(np.array(ours.size) + gap, theirs.size, atol=1e-12)
    assert plan_from_env(LYING, [(7, 3)], grid).path == ((3, 0),)


def test_plan_from_moving_block_masks():
    from goalrl.envs.blocks import STANDING, paint

    grid = (8, 12)
    masks = [paint([(STANDING, r, 4)], grid) > 0 for r in (0, 1, 2, 3)]
    plan = plan_from_masks(masks)
    assert plan.orientation == "standing"
    assert plan.path == ((4, 3), (4, 2), (4, 1), (4, 0))
    with pytest.raises(ValueError, match="covers 0 cells"):
        plan_from_masks([np.zeros(grid, bool)])


def test_robot_cells_are_env_placements_with_the_rows_flipped():
    from goalrl.envs.blocks import LYING, STANDING

    layout = layout_for_grid((8, 12))
    assert layout.grid_size == (8, 12)
    assert layout.placement("lying", (3, 0)) == (LYING, 7, 3)  # on the table: the env's last row
    assert layout.placement("standing", (6, 1)) == (STANDING, 2, 6)
    for orient in (LYING, STANDING):
        assert [flip_row(orient, flip_row(orient, r, 8), 8) for r in range(8)] == list(range(8))
    layout.check("standing", (0, 3))  # rows 3..7 of 8
    with pytest.raises(ValueError, match="standing block at cell \\(0, 4\\) leaves the 12 x 8 grid"):
        layout.check("standing", (0, 4))
    with pytest.raises(ValueError, match="unknown orientation 'upright'"):
        layout.block("upright", (0, 0))
