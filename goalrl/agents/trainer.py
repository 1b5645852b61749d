"""Train GDQN / DQN with the paper's epoch protocol on TorchRL collectors and replay buffers.

``train(cfg, out_dir)`` runs top to bottom: seed -> envs -> Q actor -> loss + target updater ->
replay buffer (uniform, or ``HERReplayBuffer``) -> ``Collector`` writing into it -> epochs of
``epoch_steps`` env steps with ``updates_per_batch`` learner steps per collector batch -> a greedy
test epoch after each -> results.json, checkpoints, learning curve. Returns the results dict.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import EnvBase
from torchrl.modules import EGreedyModule, QValueActor
from tqdm import tqdm

from goalrl import __version__
from goalrl.agents.config import TrainConfig
from goalrl.agents.epochs import TestMetrics, best_epoch, run_test_epoch
from goalrl.agents.gdqn import GDQNLoss, make_target_updater
from goalrl.agents.her import make_her_buffer
from goalrl.agents.networks import make_qvalue_actor
from goalrl.agents.policy import CHECKPOINTS, save_checkpoint
from goalrl.core.figures import Panel, plot_learning_curve
from goalrl.core.io import atomic_write_text

TEST_SEED_OFFSET = 1_000_003  # test envs draw episodes independent of the training envs


def make_env(cfg: TrainConfig, n_envs: int, seed: int) -> EnvBase:
    """The batched env of a config (``batch_size=[n_envs]``)."""
    if cfg.env == "navigation":
        from goalrl.envs.gridworld import GridNavigationEnv

        return GridNavigationEnv(
            cfg.size, batch_size=[n_envs], max_steps=cfg.max_episode_steps, seed=seed
        )
    from goalrl.envs.stacking import TargetStackingEnv

    kwargs: dict[str, Any] = {"max_steps": cfg.max_episode_steps} if cfg.max_episode_steps else {}
    return TargetStackingEnv(
        n_blocks=cfg.blocks, backend=cfg.backend, reward=cfg.reward, batch_size=[n_envs],
        seed=seed, **kwargs,
    )


def grid_shape_of(env: EnvBase) -> tuple[int, int]:
    """(H, W) of the env's observation grid."""
    shape = env.observation_spec["observation"].shape
    return int(shape[-2]), int(shape[-1])


def epsilon_at(cfg: TrainConfig, frames: int) -> float:
    """Linear annealing eps_start -> eps_end over ``cfg.anneal_steps`` env steps, then fixed."""
    frac = min(1.0, frames / max(1, cfg.anneal_steps))
    return cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)


class Learner:
    """Loss, optimizer and target updater of one Q actor; ``update(batch) -> loss``."""

    def __init__(self, actor: QValueActor, cfg: TrainConfig) -> None:
        self.loss = GDQNLoss(
            actor, gamma=cfg.gamma, double_dqn=cfg.double_dqn, loss_function=cfg.loss_function
        )
        self.optim = torch.optim.Adam(self.loss.parameters(), lr=cfg.lr)
        self.updater = make_target_updater(
            self.loss, mode=cfg.target_update, period=cfg.target_period, tau=cfg.tau  # type: ignore[arg-type]
        )
        self.steps = 0

    def update(self, batch: Any) -> float:
        loss = self.loss(batch)["loss"]
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.loss.parameters(), 10.0)
        self.optim.step()
        self.updater.step()
        self.steps += 1
        return float(loss.detach())


def make_buffer(cfg: TrainConfig) -> TensorDictReplayBuffer:
    """Uniform replay over uint8 grids, or HER relabelling ('future') when ``cfg.her``."""
    storage = LazyTensorStorage(int(cfg.buffer_size or 0))
    if cfg.her:
        return make_her_buffer(cfg, storage)
    return TensorDictReplayBuffer(storage=storage)


def make_collector(
    cfg: TrainConfig, env: EnvBase, policy: TensorDictSequential, buffer: TensorDictReplayBuffer
) -> Collector:
    """A ``Collector`` of ``frames_per_batch`` env steps per batch.

    With HER the collector writes whole trajectories into ``buffer`` itself (episodes contiguous,
    as ``HERReplayBuffer`` needs); otherwise it yields ``[N, k]`` batches that the loop extends.
    """
    fpb = cfg.frames_per_batch
    total = -(-int(cfg.steps or 0) // fpb) * fpb
    her = {"replay_buffer": buffer, "replay_write_mode": "trajectory"} if cfg.her else {}
    return Collector(
        env, policy, frames_per_batch=fpb, total_frames=total,
        auto_register_policy_transforms=False, **her,
    )


def test_env_count(cfg: TrainConfig, env: EnvBase) -> int:
    """Test envs: few enough that each runs >= 4 time limits, so long episodes can finish too."""
    limit = int(getattr(env, "max_steps", 0) or 50)
    return max(1, min(cfg.n_envs, int(cfg.test_steps or 1) // (4 * limit)))


def train(cfg: TrainConfig, out_dir: str | Path, *, progress: bool = True) -> dict[str, Any]:
    """Run one training run; write ``out_dir``/results.json, checkpoints, curve; return results."""
    cfg = cfg.resolved()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    start, cpu_start = time.perf_counter(), time.process_time()
    env = make_env(cfg, cfg.n_envs, cfg.seed)
    test_env = make_env(cfg, test_env_count(cfg, env), cfg.seed + TEST_SEED_OFFSET)
    shape, n_actions = grid_shape_of(env), int(env.action_spec.space.n)
    actor = make_qvalue_actor(
        shape, n_actions, use_goal=cfg.agent == "gdqn", arch=cfg.arch, hidden=cfg.hidden  # type: ignore[arg-type]
    )
    history = _run_epochs(cfg, env, test_env, actor, out, shape, n_actions, progress)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    if cfg.record:
        _record(cfg, out, test_env, shape)
    results = summarize(cfg, history, wall)
    results["cpu_time_s"] = round(cpu, 2)  # this process's CPU time: the one-core cost on a shared machine
    atomic_write_text(out / "results.json", json.dumps(results, indent=2, sort_keys=True))
    plot_learning_curve(history, out / "learning_curve.png", title=run_title(cfg), panels=[Panel(
        {"success_rate": "success rate (SR)", "overlap_ratio": "overlap ratio (OR)"},
        ylabel="test metric", ylim=(-0.02, 1.02), legend="lower right")])
    return results


def _run_epochs(
    cfg: TrainConfig, env: EnvBase, test_env: EnvBase, actor: QValueActor, out: Path,
    shape: tuple[int, int], n_actions: int, progress: bool,
) -> list[dict[str, Any]]:
    """The epoch loop: collect + learn, test after every ``epoch_steps`` env steps."""
    egreedy = EGreedyModule(env.action_spec, eps_init=cfg.eps_start, eps_end=cfg.eps_end)
    policy = TensorDictSequential(actor, egreedy)
    learner, buffer = Learner(actor, cfg), make_buffer(cfg)
    collector = make_collector(cfg, env, policy, buffer)
    history: list[dict[str, Any]] = []
    frames, losses, tic = 0, [], time.perf_counter()
    save: dict[str, Any] = {"config": cfg.to_dict(), "grid_shape": shape, "n_actions": n_actions}
    bar = tqdm(total=cfg.steps, disable=not progress, desc=run_title(cfg), unit="step")
    for batch in collector:
        if batch is not None:  # rollout mode: [N, k] -> N * k transitions, in any order
            buffer.extend(batch.reshape(-1))
        frames += cfg.frames_per_batch
        bar.update(cfg.frames_per_batch)
        egreedy.eps.data.fill_(epsilon_at(cfg, frames))
        if frames >= int(cfg.learning_starts or 0) and len(buffer) >= cfg.batch_size:
            big = buffer.sample(cfg.batch_size * int(cfg.updates_per_batch or 1))  # k minibatches
            losses += [learner.update(mb) for mb in big.split(cfg.batch_size)]
        while frames >= (len(history) + 1) * int(cfg.epoch_steps or 1) and len(history) < cfg.epochs:
            metrics, _ = run_test_epoch(test_env, actor, int(cfg.test_steps or 1))
            history.append(_epoch_row(len(history), frames, egreedy, metrics, losses, tic))
            losses, tic = [], time.perf_counter()
            bar.set_postfix(sr=f"{metrics.success_rate:.2f}", eps=f"{float(egreedy.eps):.2f}")
            if best_epoch(history) == len(history) - 1:
                save_checkpoint(out / CHECKPOINTS["best"], actor, epoch=len(history) - 1, **save)
    bar.close()
    collector.shutdown()
    save_checkpoint(out / CHECKPOINTS["final"], actor, epoch=len(history) - 1, **save)
    return history


def _epoch_row(
    epoch: int, frames: int, egreedy: EGreedyModule, m: TestMetrics, losses: list[float], tic: float
) -> dict[str, Any]:
    return {
        "epoch": epoch,
        "steps": frames,
        "epsilon": round(float(egreedy.eps), 4),
        "success_rate": m.success_rate,
        "overlap_ratio": m.overlap_ratio,
        "episodes": m.episodes,
        "successes": m.successes,
        "loss": sum(losses) / len(losses) if losses else None,
        "epoch_wall_s": round(time.perf_counter() - tic, 3),
    }


def summarize(cfg: TrainConfig, history: list[dict[str, Any]], wall: float) -> dict[str, Any]:
    """The results.json payload: best-epoch SR (and OR), final SR, history, config, wall time."""
    best = best_epoch(history)
    return {
        "schema": "goalrl.rl.results/1",
        "goalrl_version": __version__,
        "success_rate": history[best]["success_rate"],
        "overlap_ratio": history[best]["overlap_ratio"],
        "best_epoch": best,
        "final_success_rate": history[-1]["success_rate"],
        "final_overlap_ratio": history[-1]["overlap_ratio"],
        "history": history,
        "config": cfg.to_dict(),
        "wall_time_s": round(wall, 2),
        "steps_per_s": round(int(cfg.steps or 0) / wall, 1),
        "seed": cfg.seed,
    }


def run_title(cfg: TrainConfig) -> str:
    """Short label of a run, e.g. ``gdqn navigation 5x5`` or ``gdqn+distance stacking 3 blocks``."""
    agent = cfg.agent + ("" if cfg.reward == "sparse" else f"+{cfg.reward}") + ("+her" if cfg.her else "")
    where = f"{cfg.size}x{cfg.size}" if cfg.env == "navigation" else f"{cfg.blocks} blocks"
    return f"{agent} {cfg.env} {where}"


def _record(cfg: TrainConfig, out: Path, test_env: EnvBase, shape: tuple[int, int]) -> None:
    """Record one greedy test epoch of the best policy to ``cfg.record`` (rerun .rrd)."""
    from goalrl.agents.policy import load_policy
    from goalrl.core.recording import record_rollout

    actor = load_policy(out, "best")
    _, rollout = run_test_epoch(test_env, actor, int(cfg.test_steps or 1))
    names = getattr(test_env, "action_names", None)
    record_rollout(str(cfg.record), rollout, title=run_title(cfg), action_names=names)
