"""Policy episodes -> Baxter plans -> execution under full physics -> recording (goalrl.robot.episode)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
import torch

from goalrl.envs import TargetStackingEnv
from goalrl.envs.rollouts import OUTCOMES, first_outcomes, rollout_policy
from goalrl.envs.stacking import DOWN
from goalrl.robot.episode import (
    RobotEpisode,
    first_disturbance,
    plans_of,
    record_episode,
    run_robot_episode,
)
from goalrl.robot.recording import read_robot_recording
from goalrl.robot.sim import RIGHT_ARM

RECIPE = Path(__file__).resolve().parents[1] / "recipes" / "baxter_target_stacking.py"
SEED = 3  # v0 pool: tower-2, first block spawned one column left of the target


def expert(env: TargetStackingEnv):
    """The env's scripted planner as a policy (writes ``action``)."""
    return lambda td: td.set("action", env.expert_action())


def always_down(td):
    return td.set("action", torch.full(td.batch_size, DOWN))


@pytest.fixture(scope="module")
def episode() -> RobotEpisode:
    env = TargetStackingEnv(2, batch_size=[1], seed=SEED, pool="v0")
    return run_robot_episode(expert(env), env, frame_every=8)


def test_expert_episode_is_built_by_baxter_and_stands(episode):
    assert episode.rollout.target == "tower-2" and episode.rollout.outcome == "success"
    assert episode.env_success and episode.robot_built and episode.standing and episode.success
    assert episode.errors.shape == (2,) and episode.errors.max() < episode.tau == 0.003
    assert [lg.event for lg in episode.logs].count("release") == 2


def test_plans_end_on_the_target_cells(episode):
    env = TargetStackingEnv(2, batch_size=[1], seed=SEED, pool="v0")
    target = env.pool[[t.name for t in env.pool].index("tower-2")]
    h = env.grid_size[0]
    rest = [(col, h - row - 1) for _, row, col in target.placements(env.grid_size)]
    assert [p.path[-1] for p in episode.plans] == rest
    assert all(p.orientation == "lying" for p in episode.plans)


def test_rollout_is_deterministic_for_a_seed(episode):
    env = TargetStackingEnv(2, batch_size=[1], seed=SEED, pool="v0")
    again = rollout_policy(expert(env), env)
    assert again.actions == episode.rollout.actions
    assert plans_of(again) == episode.plans


def test_recording_holds_the_robot_joints(episode, tmp_path):
    counts = record_episode(tmp_path / "ep.rrd", episode)
    rows = read_robot_recording(tmp_path / "ep.rrd")
    for name in RIGHT_ARM:
        assert rows[f"robot/joints/{name}"] == counts["steps"] == len(episode.logs)
    assert rows["robot/camera"] == counts["frames"] > 0
    assert rows["robot/blocks"] == len(episode.logs)


def test_collapsing_block_is_kept_for_the_robot():
    env = TargetStackingEnv(2, batch_size=[1], seed=SEED, pool="v0")
    ro = rollout_policy(always_down, env)
    assert ro.outcome == "collapse" and not ro.success
    assert [p.path[-1] for p in plans_of(ro)] == [(2, 0), (6, 1)]  # 4 of 5 cells overhang


def test_first_outcomes_of_batched_episodes():
    env = TargetStackingEnv(2, batch_size=[8], seed=0)
    assert first_outcomes(expert(env), env) == ["success"] * 8
    outs = first_outcomes(always_down, TargetStackingEnv(2, batch_size=[8], seed=0))
    assert set(outs) <= set(OUTCOMES) and "success" not in outs


def test_rollout_needs_a_single_env():
    with pytest.raises(ValueError, match="batch_size \\[1\\]"):
        rollout_policy(always_down, TargetStackingEnv(2, batch_size=[2], seed=0))


@pytest.mark.slow
def test_recipe_smoke(tmp_path: Path):
    spec = importlib.util.spec_from_file_location("baxter_recipe", RECIPE)
    assert spec is not None and spec.loader is not None
    recipe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recipe)
    argv = ["--scale", "smoke", "--blocks", "2", "--runs", str(tmp_path / "runs"),
            "--results", str(tmp_path / "res"), "--record", str(tmp_path / "ep.rrd")]
    assert recipe.main(argv) == 0
    res = json.loads((tmp_path / "res" / "baxter_target_stacking.json").read_text())
    assert len(res["rows"]) == 7 and all(r["paper"]["SR"] is None for r in res["rows"])  # no robot
    assert res["rows"][4]["label"] == "2 blocks, mujoco env (8 ep.)"  # the fourth judging engine
    assert res["config"]["reward"] == "placement"  # the best variant, GDQN+PL
    assert (tmp_path / "runs" / "smoke" / "gdqn_pl_2b" / "results.json").is_file()
    assert res["rows"][0]["label"] == "2 blocks, the policy's training run (5 test epochs)"
    policy = {"policy SR (best ckpt)", "policy SR (final ckpt)"}  # on by default, ± its SE
    assert set(res["rows"][0]["ours"]) == {"SR", "final SR", "last-10 SR", *policy}
    assert set(res["rows"][0]["spread"]) == policy
    assert res["extra"]["2 blocks"]["policy_sr"]["episodes"] == 100  # smoke scale
    assert res["rows"][-1]["label"] == "2 blocks, Baxter-executed (1 ep.)"
    executed = [e for e in res["extra"]["2 blocks"]["robot_episodes"] if e["errors_mm"]]
    if executed:  # the smoke policy released a block: Baxter placed it and it was recorded
        assert read_robot_recording(tmp_path / "ep.rrd")["robot/joints/right_s0"] > 0
    with pytest.raises(SystemExit):
        recipe.main([*argv[:2], "--blocks", "5", *argv[4:]])  # no policy steps for 5 blocks


def test_expert_episode_has_no_disturbance(episode):
    assert first_disturbance(episode) is None


def test_collapse_in_the_env_falls_on_baxter_too():
    env = TargetStackingEnv(2, batch_size=[1], seed=SEED, pool="v0")
    ep = run_robot_episode(always_down, env, check_seconds=0.5)
    assert ep.rollout.outcome == "collapse" and not ep.standing and not ep.success
    d = first_disturbance(ep)
    assert d is not None and d.moved_block == 1 and d.displacement > ep.tau
    assert ep.settle[0] < ep.tau < ep.settle[1]  # the base stays, the overhanging block falls


def test_policy_note_names_what_the_given_run_is(load_recipe, tmp_path: Path) -> None:
    recipe = load_recipe("baxter_target_stacking")
    config = {"agent": "gdqn", "reward": "placement", "hidden": 256, "steps": 2_000_000}
    (tmp_path / "results.json").write_text(json.dumps({"config": {**config, "double_dqn": True}}))
    assert recipe.policy_note(4, str(tmp_path), given=True) == (
        f"4 blocks: the policy of the run given with --run-4 ({tmp_path}: GDQN with the placement "
        "reward, a Q network of 2 x 256 hidden units, Double DQN target (ours), 2000000 training "
        "steps).")
    (tmp_path / "results.json").write_text(json.dumps({"config": config}))
    assert "hidden units, 2000000 training steps" in recipe.policy_note(4, str(tmp_path), given=True)
