"""GDQN trainer: it learns, results.json schema, determinism, checkpoints, recording, CLI."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from goalrl.agents.config import TrainConfig
from goalrl.agents.policy import load_policy
from goalrl.agents.trainer import METRICS_DIR, train
from goalrl.cli import main
from goalrl.core.provenance import provenance
from goalrl.core.recording import summarize_recording
from goalrl.experiments.runs import cached_result

TINY = ["--env", "navigation", "--steps", "600", "--epochs", "3", "--n-envs", "4", "--no-progress"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    rrd = out / "test.rrd"
    assert main(["rl", "train", *TINY, "--out", str(out), "--record", str(rrd), "--device", "cpu"]) == 0
    return out


def test_gdqn_learns_5x5_navigation(tmp_path: Path) -> None:
    cfg = TrainConfig(env="navigation", size=5, steps=20_000, epochs=20, updates_per_batch=16, seed=0)
    res = train(cfg, tmp_path, progress=False)
    assert res["success_rate"] >= 0.9
    assert res["history"][0]["success_rate"] < 0.5  # it did not start out solved


def test_results_json_schema(tiny_run: Path) -> None:
    res = json.loads((tiny_run / "results.json").read_text())
    assert res["schema"] == "goalrl.rl.results/1"
    assert {"success_rate", "final_success_rate", "overlap_ratio", "best_epoch", "history",
            "config", "wall_time_s", "steps_per_s", "seed"} <= set(res)
    assert len(res["history"]) == 3 and res["config"]["epoch_steps"] == 200
    assert res["success_rate"] == max(row["success_rate"] for row in res["history"])
    assert res["overlap_ratio"] is None  # navigation has no OR
    assert (tiny_run / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"


def test_metrics_go_to_the_csv_logger(tiny_run: Path) -> None:
    res = json.loads((tiny_run / "results.json").read_text())
    assert res["config"]["device"] == "cpu" and res["config"]["logger"] == "csv"
    scalars = tiny_run / METRICS_DIR / "scalars"
    assert {p.stem for p in scalars.glob("*.csv")} == {
        "success_rate", "epsilon", "loss", "episodes", "epoch_wall_s"}  # navigation has no OR
    for name in ("success_rate", "epsilon", "episodes"):
        rows = list(csv.reader((scalars / f"{name}.csv").open()))
        assert [(int(step), float(v)) for step, v in rows] == [
            (h["steps"], float(h[name])) for h in res["history"]]


def test_no_logger_writes_no_metrics(tmp_path: Path) -> None:
    cfg = TrainConfig(env="navigation", steps=200, epochs=2, n_envs=4, frames_per_batch=16,
                      test_steps=20, logger="none", device="cpu")
    train(cfg, tmp_path, progress=False)
    assert (tmp_path / "results.json").is_file() and not (tmp_path / METRICS_DIR).exists()


def test_finished_runs_match_configs_with_new_default_fields(tmp_path: Path) -> None:
    cfg = TrainConfig(env="navigation", steps=200, epochs=2)
    old = cfg.resolved().to_dict()
    del old["device"], old["logger"]  # a results.json written before these fields existed
    res = {"config": old, "success_rate": 0.5, "provenance": provenance()}  # code unchanged
    (tmp_path / "results.json").write_text(json.dumps(res))
    assert cached_result(cfg, tmp_path) == res
    assert cached_result(dataclasses.replace(cfg, device="cpu"), tmp_path) is None
    assert cached_result(dataclasses.replace(cfg, seed=1), tmp_path) is None
    del res["provenance"]  # a run written before runs recorded their code: trained again
    (tmp_path / "results.json").write_text(json.dumps(res))
    assert cached_result(cfg, tmp_path) is None


def test_load_policy_acts_greedily(tiny_run: Path) -> None:
    policy = load_policy(tiny_run)
    td = TensorDict(observation=torch.zeros(3, 5, 5, dtype=torch.uint8),
                    desired_goal=torch.ones(3, 5, 5, dtype=torch.uint8), batch_size=[3])
    out = policy(td)
    assert out["action"].shape == (3,)
    assert torch.equal(out["action"], out["action_value"].argmax(-1))
    with pytest.raises(FileNotFoundError, match="no checkpoint at"):
        load_policy(tiny_run / "missing")


def test_same_seed_same_history(tmp_path: Path) -> None:
    cfg = TrainConfig(env="navigation", steps=800, epochs=4, n_envs=4, frames_per_batch=16, seed=3)
    a = train(cfg, tmp_path / "a", progress=False)["history"]
    b = train(cfg, tmp_path / "b", progress=False)["history"]
    strip = [{k: v for k, v in row.items() if k != "epoch_wall_s"} for row in a]
    assert strip == [{k: v for k, v in row.items() if k != "epoch_wall_s"} for row in b]


def test_recording_reads_back(tiny_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    summary = summarize_recording(tiny_run / "test.rrd")
    assert summary["episodes"] >= 1 and summary["steps"] >= summary["episodes"]
    assert {"/rl/state", "/rl/goal", "/rl/moving_block", "/rl/q/left", "/rl/reward",
            "/rl/episode_end"} <= set(summary["entities"])
    assert main(["replay", str(tiny_run / "test.rrd"), "--print"]) == 0
    printed = capsys.readouterr().out
    assert f"{summary['episodes']} episodes, {summary['steps']} steps" in printed


def test_her_run_writes_results(tmp_path: Path) -> None:
    assert main(["rl", "train", *TINY, "--her", "--out", str(tmp_path)]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["config"]["her"] is True and len(res["history"]) == 3


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--reward", "overlap"], "navigation only has the sparse reward; drop --reward"),
        (["--steps", "10"], "--steps must be >= epochs (100), got 10"),
    ],
)
def test_cli_errors(argv: list[str], message: str, tmp_path: Path,
                    capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rl", "train", "--env", "navigation", "--out", str(tmp_path), *argv]) == 2
    assert capsys.readouterr().err.strip() == f"goalrl: error: {message}"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--device", "tpu"], "argument --device: unknown device 'tpu'; choose one of auto, cpu, cuda"),
        (["--agent", "ppo"], "argument --agent: unknown agent 'ppo'; choose one of dqn, gdqn"),
        (["--reward", "dense"],
         "argument --reward: unknown reward 'dense'; choose one of distance, overlap, placement, sparse"),
        (["--judge", "bullet"], "argument --judge: unknown backend 'bullet'; choose one of grid, mujoco, pybullet, pymunk"),
        (["--pool", "v3"], "argument --pool: unknown target pool 'v3'; choose one of v0, v1"),
    ],
)
def test_cli_choices_come_from_the_registries(argv: list[str], message: str, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rl", "train", "--env", "navigation", "--out", str(tmp_path), *argv]) == 2
    assert capsys.readouterr().err.splitlines()[0] == f"goalrl: error: {message}"


def test_replay_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(tmp_path / "nope.rrd")]) == 2
    assert f"no recording at {tmp_path / 'nope.rrd'}" in capsys.readouterr().err


def test_her_on_stacking_survives_a_wrapped_buffer(tmp_path: Path) -> None:
    # trajectory writes into a full storage: torchrl's own cache key would raise here
    cfg = TrainConfig(env="stacking", blocks=2, her=True, steps=4000, epochs=4, buffer_size=500,
                      test_steps=100, n_envs=16, frames_per_batch=64)
    res = train(cfg, tmp_path, progress=False)
    assert len(res["history"]) == 4 and res["overlap_ratio"] is not None


def test_her_needs_a_grid_reward() -> None:
    cfg = TrainConfig(env="stacking", blocks=2, reward="placement", her=True)
    with pytest.raises(ValueError, match="reward 'placement' scores block releases"):
        cfg.validate()
    TrainConfig(env="stacking", blocks=2, reward="placement").validate()  # without HER it is fine


def _episodes(done: list[list[int]], success: list[list[int]], **extra: list[list[int]]) -> TensorDict:
    """A hand-made rollout [N, T] with the next/ entries ``episode_metrics`` reads."""
    b = lambda v: torch.tensor(v, dtype=torch.bool).unsqueeze(-1)  # noqa: E731
    nxt = {"done": b(done), "is_success": b(success)}
    nxt.update({k: torch.tensor(v).unsqueeze(-1) for k, v in extra.items()})
    return TensorDict(next=TensorDict(nxt, batch_size=[len(done), len(done[0])]),
                      batch_size=[len(done), len(done[0])])


def test_episode_metrics_count_finished_episodes_only() -> None:
    from goalrl.agents.epochs import episode_metrics

    # env 0: a success, a failure, then an episode still running; env 1: never finishes
    m = episode_metrics(_episodes([[0, 1, 0, 1, 0], [0, 0, 0, 0, 0]], [[0, 1, 0, 0, 0], [0, 0, 0, 0, 0]]))
    assert (m.success_rate, m.episodes, m.successes, m.unfinished, m.overlap_ratio) == (0.5, 2, 1, 2, None)
    none = episode_metrics(_episodes([[0, 0]], [[0, 0]]))
    assert (none.success_rate, none.episodes, none.unfinished) == (0.0, 0, 1)


def test_episode_metrics_shortest_path_rule_and_overlap() -> None:
    from goalrl.agents.epochs import episode_metrics

    # navigation: both reach the goal, only the first in the shortest number of steps
    nav = _episodes([[0, 1, 0, 0, 1]], [[0, 1, 0, 0, 1]], episode_steps=[[1, 2, 1, 2, 3]],
                    shortest_path=[[2, 2, 2, 2, 2]])
    assert (episode_metrics(nav).success_rate, episode_metrics(nav).episodes) == (0.5, 2)
    # stacking: OR is the mean end-scene overlap of the finished episodes (not of every step)
    ratios = torch.tensor([[0.2, 1.0, 0.4, 0.5]]).unsqueeze(-1)
    stack = _episodes([[0, 1, 0, 1]], [[0, 1, 0, 0]])
    stack.set(("next", "overlap_ratio"), ratios)
    m = episode_metrics(stack)
    assert m.success_rate == 0.5 and m.overlap_ratio == pytest.approx(0.75) and m.unfinished == 0


def test_test_epoch_ends_when_episodes_never_do() -> None:
    from goalrl.agents.epochs import run_test_epoch
    from goalrl.agents.networks import make_qvalue_actor
    from goalrl.envs import GridNavigationEnv

    env = GridNavigationEnv(size=5, batch_size=[4], seed=0)  # no time limit: ends only at the goal
    actor = make_qvalue_actor((5, 5), 4)
    with torch.no_grad():  # always "left": stuck at the left wall unless the goal lies on the way
        for p in actor.parameters():
            p.zero_()
        list(actor.parameters())[-1][0] = 1.0
    m, rollout = run_test_epoch(env, actor, test_steps=400)
    assert rollout.shape == (4, 100) and (rollout["action"] == 0).all()
    assert m.unfinished == 4  # every env ends the epoch stuck, unfinished and not counted
    assert m.success_rate == (1.0 if m.episodes else 0.0)  # the finished ones went straight left


def test_stacking_judged_by_pybullet(tmp_path: Path) -> None:
    cfg = TrainConfig(env="stacking", blocks=2, judge="pybullet", steps=400, epochs=2, n_envs=8,
                      frames_per_batch=32, test_steps=60, device="cpu", logger="none")
    res = train(cfg, tmp_path, progress=False)
    judged = res["final_judged"]
    assert set(judged) == {"pybullet", "grid"} and res["config"]["judge"] == "pybullet"
    assert all(j["episodes"] >= 1 and 0.0 <= j["success_rate"] <= 1.0 for j in judged.values())
    with pytest.raises(ValueError, match="--judge picks the stability backend of the test epochs; navigation has none"):
        TrainConfig(judge="grid").validate()
    assert "final_judged" not in train(dataclasses.replace(cfg, judge=None), tmp_path / "grid", progress=False)


def test_cli_aliases_double_and_max_steps(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["rl", "train", *TINY, "--double", "--max-steps", "7", "--out", str(out)]) == 0
    config = json.loads((out / "results.json").read_text())["config"]
    assert config["double_dqn"] is True and config["max_episode_steps"] == 7
    assert main(["rl", "train", *TINY, "--out", str(tmp_path / "plain")]) == 0
    plain = json.loads((tmp_path / "plain" / "results.json").read_text())["config"]
    assert plain["double_dqn"] is False and plain["max_episode_steps"] is None and plain["pool"] == "v1"


def test_legacy_configs_mean_what_they_meant() -> None:
    from goalrl.agents.config import from_dict

    old = TrainConfig(env="navigation", size=7).to_dict()
    del old["pool"], old["judge"]  # written before issue 17
    cfg = from_dict(old)
    assert (cfg.pool, cfg.max_episode_steps) == ("v0", 28)  # the v0 pools, 4 x size steps
    assert from_dict(TrainConfig(env="navigation").to_dict()).max_episode_steps is None
