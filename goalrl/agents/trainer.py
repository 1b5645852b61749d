"""Train GDQN / DQN with the paper's epoch protocol on TorchRL collectors and replay buffers.

``train(cfg, out_dir)`` runs top to bottom: seed -> envs (``goalrl.envs.registry.make_env``, any
registered env) -> Q actor -> loss + target updater -> replay buffer (uniform, or
``HERReplayBuffer``) -> ``Collector`` writing into it -> epochs of ``epoch_steps`` env steps with
``updates_per_batch`` learner steps per collector batch -> a greedy test epoch after each ->
results.json, checkpoints, learning curve, metrics (TorchRL logger). Returns the results dict.

``cfg.device``: the Q networks, the replay storage and the sampled batches live there; the envs
step on the CPU and the collector moves data between the two.

``cfg.judge``: the stability backend of the test envs (training stays on ``cfg.backend``); when it
differs, the final policy is tested once more under each of the two on the same test seed, and
results.json ``final_judged`` holds both (``{backend: {success_rate, overlap_ratio, episodes}}``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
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
from goalrl.agents.lean import LeanSteps
from goalrl.agents.networks import make_qvalue_actor
from goalrl.agents.policy import CHECKPOINTS, checkpoint_path, save_checkpoint, write_payload
from goalrl.agents.registry import AGENTS
from goalrl.agents.resume import (
    Clock,
    capture,
    load_collector_state,
    load_env_state,
    read_resume_state,
    resume_path,
    set_rng_state,
)
from goalrl.core.devices import resolve_device
from goalrl.core.figures import Panel, plot_learning_curve
from goalrl.core.io import atomic_write_text
from goalrl.core.logs import plain_torchrl_logs
from goalrl.core.provenance import code_record, provenance
from goalrl.envs.registry import ENVS, make_env_from_config

TEST_SEED_OFFSET = 1_000_003  # test envs draw episodes independent of the training envs


METRICS = ("success_rate", "overlap_ratio", "epsilon", "loss", "episodes", "epoch_wall_s")
METRICS_DIR = "metrics"  # RUN/metrics/scalars/<metric>.csv with the csv logger


def make_env(cfg: TrainConfig, n_envs: int, seed: int) -> EnvBase:
    """The batched env of a config (``batch_size=[n_envs]``)."""
    return make_env_from_config(cfg, batch_size=[n_envs], seed=seed)


def grid_shape_of(env: EnvBase) -> tuple[int, int]:
    """(H, W) of the env's observation grid."""
    shape = env.observation_spec["observation"].shape
    return int(shape[-2]), int(shape[-1])


def epsilon_at(cfg: TrainConfig, frames: int) -> float:
    """Linear annealing eps_start -> eps_end over ``cfg.anneal_steps`` env steps, then fixed."""
    frac = min(1.0, frames / max(1, cfg.anneal_steps))
    return cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)


class Learner:
    """Loss, optimizer and target updater of one Q actor; ``update(batch) -> loss``, and
    ``learn(buffer, batch_size, k) -> losses``: k updates on one replay draw.

    ``lean`` (default): ``learn`` runs ``goalrl.agents.lean.LeanSteps``, ``update``'s arithmetic
    op for op on plain tensors (bit-identical weights, optimizer state and losses), wherever the
    buffer, network and optimizer are the plain ones; ``lean=False``: always ``update``."""

    def __init__(self, actor: QValueActor, cfg: TrainConfig, *, lean: bool = True) -> None:
        self.loss = GDQNLoss(
            actor, gamma=cfg.gamma, double_dqn=cfg.double_dqn, loss_function=cfg.loss_function
        )
        # foreach: one kernel per op over all parameters, bit-identical to the per-tensor loop
        self.optim = torch.optim.Adam(self.loss.parameters(), lr=cfg.lr, foreach=True)
        self.updater = make_target_updater(
            self.loss, mode=cfg.target_update, period=cfg.target_period, tau=cfg.tau  # type: ignore[arg-type]
        )
        self.steps = 0
        self.lean = lean

    def learn(self, buffer: TensorDictReplayBuffer, batch_size: int, k: int) -> list[float]:
        """k updates of ``batch_size`` transitions: one draw of ``batch_size * k`` from
        ``buffer``, split in k minibatches; the k losses."""
        steps = LeanSteps.of(self, buffer) if self.lean else None
        if steps is not None:
            return steps.run(batch_size, k)
        big = buffer.sample(batch_size * k)
        return [self.update(mb) for mb in big.split(batch_size)]

    def update(self, batch: Any) -> float:
        loss = self.loss(batch)["loss"]
        self.optim.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.loss.parameters(), 10.0, foreach=True)
        self.optim.step()
        self.updater.step()
        self.steps += 1
        return float(loss.detach())


def make_buffer(cfg: TrainConfig, device: torch.device | None = None) -> TensorDictReplayBuffer:
    """Uniform replay over uint8 grids (on ``device``), or HER relabelling ('future') when ``cfg.her``."""
    storage = LazyTensorStorage(int(cfg.buffer_size or 0), device=device or "cpu")
    if cfg.her:
        return make_her_buffer(cfg, storage)
    return TensorDictReplayBuffer(storage=storage)


def make_collector(
    cfg: TrainConfig, env: EnvBase, policy: TensorDictSequential, buffer: TensorDictReplayBuffer,
    device: torch.device | None = None,
) -> Collector:
    """A ``Collector`` of ``frames_per_batch`` env steps per batch.

    With HER the collector writes whole trajectories into ``buffer`` itself (episodes contiguous,
    as ``HERReplayBuffer`` needs); otherwise it yields ``[N, k]`` batches that the loop extends.
    """
    fpb = cfg.frames_per_batch
    total = -(-int(cfg.steps or 0) // fpb) * fpb
    her = {"replay_buffer": buffer, "replay_write_mode": "trajectory"} if cfg.her else {}
    # off the CPU the collector casts env outputs to the policy's device and stores there
    moves = {} if device is None or device.type == "cpu" else {
        "env_device": env.device, "policy_device": device, "storing_device": device}
    return Collector(
        env, policy, frames_per_batch=fpb, total_frames=total,
        auto_register_policy_transforms=False, **her, **moves,
    )


def make_logger(cfg: TrainConfig, out: Path) -> Any:
    """The TorchRL logger of ``cfg.logger`` writing under ``out`` (None for ``none``)."""
    if cfg.logger == "none":
        return None
    if cfg.logger == "csv":
        from torchrl.record.loggers import CSVLogger

        shutil.rmtree(out / METRICS_DIR, ignore_errors=True)  # its files append: start afresh
        return CSVLogger(exp_name=METRICS_DIR, log_dir=str(out))
    import importlib.util

    if importlib.util.find_spec(cfg.logger) is None:  # the package is named as the logger
        raise ValueError(f"logger {cfg.logger!r} needs the {cfg.logger} package: pip install {cfg.logger}")
    if cfg.logger == "tensorboard":
        from torchrl.record.loggers import TensorboardLogger

        return TensorboardLogger(exp_name=METRICS_DIR, log_dir=str(out))
    import inspect

    from torchrl.record.loggers import WandbLogger

    # TorchRL >= 0.15 logs the Python packages as config["env"], over the run's own "env" (the
    # environment's name): keep the run's config whole.
    takes = inspect.signature(WandbLogger.__init__).parameters
    quiet = {"log_env_packages": False} if "log_env_packages" in takes else {}
    return WandbLogger(exp_name=run_title(cfg), save_dir=str(out), project="goalrl",
                       config=cfg.to_dict(), **quiet)


def log_epoch(logger: Any, row: dict[str, Any]) -> None:
    """One test epoch's metrics (those that are set), at its env step."""
    if logger is None:
        return
    for name in METRICS:
        if row.get(name) is not None:
            logger.log_scalar(name, float(row[name]), step=int(row["steps"]))


def test_env_count(cfg: TrainConfig, env: EnvBase) -> int:
    """Test envs: few enough that each runs >= 4 time limits (50 steps where there is none, as in
    navigation by default), so long episodes can finish too."""
    limit = int(getattr(env, "max_steps", 0) or 50)
    return max(1, min(cfg.n_envs, int(cfg.test_steps or 1) // (4 * limit)))


def make_test_env(cfg: TrainConfig, env: EnvBase, backend: str | None = None) -> EnvBase:
    """The test envs of a run: ``backend`` (default: the judge, else the training backend) judges."""
    judged = dataclasses.replace(cfg, backend=backend or cfg.judge or cfg.backend)
    return make_env(judged, test_env_count(cfg, env), cfg.seed + TEST_SEED_OFFSET)


def judge_final(cfg: TrainConfig, env: EnvBase, actor: QValueActor) -> dict[str, dict[str, Any]]:
    """The final policy's test epoch under the judge and under the training backend (same seed)."""
    judged: dict[str, dict[str, Any]] = {}
    for backend in dict.fromkeys((str(cfg.judge or cfg.backend), cfg.backend)):
        test_env = make_test_env(cfg, env, backend)
        m, _ = run_test_epoch(test_env, actor, int(cfg.test_steps or 1))
        test_env.close()
        judged[backend] = {"success_rate": m.success_rate, "overlap_ratio": m.overlap_ratio,
                           "episodes": m.episodes}
    return judged


def train(
    cfg: TrainConfig, out_dir: str | Path, *, progress: bool = True, resume: bool = False,
    fingerprint: bool = False, keep_every: int = 0,
) -> dict[str, Any]:
    """Run one training run; write ``out_dir``/results.json, checkpoints, curve; return results.

    ``resume``: go on from ``out_dir``/resume.pt (``goalrl.agents.resume``), the state a killed
    run of the same config saved at its last finished test epoch; from the start when there is
    none. The results equal those of a run that was never interrupted (bit for bit on the CPU).
    ``fingerprint`` (a ``--fingerprint`` replay, in-process: the recipe's own record names the
    code): no code record in results.json and no learning-curve figure, the same numbers.
    ``keep_every`` K > 0: also keep the weights of every K-th test epoch (0-based epochs K - 1,
    2K - 1, ...) as ``out_dir``/checkpoints/policy_epochNNN.pt, for a pick on validation episodes
    (``goalrl.agents.pick``); training is the same either way.
    """
    if keep_every < 0:
        raise ValueError(f"keep_every must be >= 0 (0: keep no epoch checkpoints), got {keep_every}")
    cfg = cfg.resolved()
    plain_torchrl_logs()  # no colour codes in logs that are no terminal
    out = Path(out_dir)
    state = read_resume_state(out, cfg) if resume else None  # refused before any work
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    device, logger = resolve_device(cfg.device), make_logger(cfg, out)
    clock = Clock(**state["clock"]) if state is not None else Clock()
    env = make_env(cfg, cfg.n_envs, cfg.seed)
    test_env = make_test_env(cfg, env)
    shape, n_actions = grid_shape_of(env), int(env.action_spec.space.n)
    actor = make_qvalue_actor(
        shape, n_actions, use_goal=AGENTS.get(cfg.agent).use_goal, arch=cfg.arch, hidden=cfg.hidden  # type: ignore[arg-type]
    ).to(device)
    history = _run_epochs(cfg, env, test_env, actor, out, shape, n_actions, progress, logger,
                          state=state, clock=clock, keep_every=keep_every)
    if logger is not None:  # TensorBoard: flush and close the event file; W&B: finish the run
        logger.close()
    wall, cpu = clock.wall(), clock.cpu()
    if cfg.record:
        _record(cfg, out, test_env, shape)
    results = summarize(cfg, history, wall)
    results["cpu_time_s"] = round(cpu, 2)  # this process's CPU time: the one-core cost on a shared machine
    results["params_sha256"] = params_sha256(actor)  # the final weights, bit for bit
    if cfg.judge not in (None, cfg.backend):
        results["final_judged"] = judge_final(cfg, env, actor)
    # git state and the code that ran (run reuse checks it)
    results["provenance"] = {} if fingerprint else provenance(cells=False)
    atomic_write_text(out / "results.json", json.dumps(results, indent=2, sort_keys=True))
    resume_path(out).unlink(missing_ok=True)  # finished: results.json says it all
    if fingerprint:
        return results
    plot_learning_curve(history, out / "learning_curve.png", title=run_title(cfg), panels=[Panel(
        {"success_rate": "success rate (SR)", "overlap_ratio": "overlap ratio (OR)"},
        ylabel="test metric", ylim=(-0.02, 1.02), legend="lower right")])
    return results


def params_sha256(module: torch.nn.Module) -> str:
    """sha256 of a module's state (every tensor's bytes, in ``state_dict`` order)."""
    state = module.state_dict().values()
    return hashlib.sha256(b"".join(t.detach().cpu().numpy().tobytes() for t in state)).hexdigest()


def _run_epochs(
    cfg: TrainConfig, env: EnvBase, test_env: EnvBase, actor: QValueActor, out: Path,
    shape: tuple[int, int], n_actions: int, progress: bool, logger: Any = None, *,
    state: dict[str, Any] | None = None, clock: Clock | None = None, keep_every: int = 0,
) -> list[dict[str, Any]]:
    """The epoch loop: collect + learn, test after every ``epoch_steps`` env steps.

    After each collector batch that finished a test epoch the resume state is saved
    (``goalrl.agents.resume``); ``state``: such a state to go on from."""
    device = next(actor.parameters()).device
    egreedy = EGreedyModule(env.action_spec, eps_init=cfg.eps_start, eps_end=cfg.eps_end).to(device)
    policy = TensorDictSequential(actor, egreedy)
    learner, buffer = Learner(actor, cfg), make_buffer(cfg, device)
    collector = make_collector(cfg, env, policy, buffer, device)
    clock = clock or Clock()
    history: list[dict[str, Any]] = []
    frames, losses = 0, []
    save: dict[str, Any] = {"config": cfg.to_dict(), "grid_shape": shape, "n_actions": n_actions}
    best: dict[str, Any] | None = None  # the best epoch's weights, for the resume state
    if state is not None:
        frames, history, best = _restore(state, cfg, learner, egreedy, buffer, (env, test_env),
                                         collector, device)
        if best is not None:  # the file may be of a later epoch the killed run did not save
            save_checkpoint(out / CHECKPOINTS["best"], actor, epoch=best["epoch"],
                            state_dict=best["state_dict"], **save)
        if cfg.logger == "csv":  # make_logger started the metrics afresh
            for row in history:
                log_epoch(logger, row)
    code: dict[str, Any] | None = None
    tic = time.perf_counter()
    bar = tqdm(total=collector.total_frames, initial=frames, disable=not progress, desc=run_title(cfg),
               unit="step")
    for batch in collector:
        if batch is not None:  # rollout mode: [N, k] -> N * k transitions, in any order
            buffer.extend(batch.reshape(-1))
        frames += cfg.frames_per_batch
        bar.update(cfg.frames_per_batch)
        egreedy.eps.data.fill_(epsilon_at(cfg, frames))
        if frames >= int(cfg.learning_starts or 0) and len(buffer) >= cfg.batch_size:
            losses += learner.learn(buffer, cfg.batch_size, int(cfg.updates_per_batch or 1))
        tested = len(history)
        while frames >= (len(history) + 1) * int(cfg.epoch_steps or 1) and len(history) < cfg.epochs:
            metrics, _ = run_test_epoch(test_env, actor, int(cfg.test_steps or 1))
            history.append(_epoch_row(len(history), frames, egreedy, metrics, losses, tic))
            log_epoch(logger, history[-1])
            losses, tic = [], time.perf_counter()
            bar.set_postfix(sr=f"{metrics.success_rate:.2f}", eps=f"{float(egreedy.eps):.2f}")
            if best_epoch(history) == len(history) - 1:
                save_checkpoint(out / CHECKPOINTS["best"], actor, epoch=len(history) - 1, **save)
                best = {"epoch": len(history) - 1,
                        "state_dict": {k: v.detach().clone() for k, v in actor.state_dict().items()}}
            if keep_every and len(history) % keep_every == 0:
                _keep(out, actor, len(history) - 1, save)
        if len(history) > tested:  # no pending losses: they were reset with the epoch
            code = code or code_record(cells=False)
            write_payload(resume_path(out), capture(
                cfg=cfg, code=code, frames=frames, history=history, learner=learner,
                egreedy=egreedy, buffer=buffer, envs=(env, test_env), collector=collector,
                best=best, clock=clock))
    bar.close()
    collector.shutdown()
    save_checkpoint(out / CHECKPOINTS["final"], actor, epoch=len(history) - 1, **save)
    return history


def _keep(out: Path, actor: QValueActor, epoch: int, save: dict[str, Any]) -> None:
    """Keep ``epoch``'s weights in ``out``/checkpoints (``rl train --keep-every``)."""
    path = checkpoint_path(out, f"epoch{epoch}")
    path.parent.mkdir(exist_ok=True)
    save_checkpoint(path, actor, epoch=epoch, **save)


def _restore(
    state: dict[str, Any], cfg: TrainConfig, learner: Learner, egreedy: EGreedyModule,
    buffer: TensorDictReplayBuffer, envs: tuple[EnvBase, ...], collector: Collector,
    device: torch.device,
) -> tuple[int, list[dict[str, Any]], dict[str, Any] | None]:
    """Load a resume state into a run built afresh; (frames, history, best)."""
    move = _mover(device)
    learner.loss.load_state_dict(state["learner"]["loss"])
    learner.optim.load_state_dict(state["learner"]["optim"])
    learner.steps = state["learner"]["steps"]
    if state["learner"]["updater_counter"] is not None:
        learner.updater.counter = state["learner"]["updater_counter"]  # type: ignore[attr-defined]
    egreedy.load_state_dict(state["egreedy"])
    buffer.load_state_dict(move(state["buffer"]))
    for env, env_state in zip(envs, state["envs"], strict=True):
        load_env_state(env, env_state)
    load_collector_state(collector, state["collector"], device)
    set_rng_state(state["rng"])
    return state["frames"], list(state["history"]), state["best"]


def _mover(device: torch.device) -> Any:
    """A function putting every tensor of a nested payload on ``device`` (identity on the CPU)."""
    if device.type == "cpu":
        return lambda obj: obj

    def move(obj: Any) -> Any:
        if isinstance(obj, torch.Tensor):
            return obj.to(device)
        if isinstance(obj, dict):
            return {k: move(v) for k, v in obj.items()}
        if isinstance(obj, list | tuple):
            return type(obj)(move(v) for v in obj)
        return obj

    return move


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
        "unfinished": m.unfinished,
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
    return " ".join(filter(None, (agent, cfg.env, ENVS.get(cfg.env).label(cfg))))


def _record(cfg: TrainConfig, out: Path, test_env: EnvBase, shape: tuple[int, int]) -> None:
    """Record one greedy test epoch of the best policy to ``cfg.record`` (rerun .rrd)."""
    from goalrl.agents.policy import load_policy
    from goalrl.core.recording import record_rollout

    actor = load_policy(out, "best")
    _, rollout = run_test_epoch(test_env, actor, int(cfg.test_steps or 1))
    names = getattr(test_env, "action_names", None)
    record_rollout(str(cfg.record), rollout, title=run_title(cfg), action_names=names)
