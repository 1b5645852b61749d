"""TrainConfig: every knob of a GDQN / DQN run, with the paper's schedule as defaults.

The paper's protocol (sections "Toy Example with Goal Integration" and "Target Stacking"): 100
epochs of E training steps, each followed by a greedy test epoch of T steps; epsilon annealed
linearly 1.0 -> 0.1 over the first 20 epochs, then fixed; a replay memory as long as the annealing.

============  =======  ====  ======
env           E        T     memory
============  =======  ====  ======
navigation 5  1 000    100   20 000
navigation 7  3 000    100   30 000
stacking      10 000   1000  200 000
============  =======  ====  ======

``steps`` (total training steps) rescales E and the memory by ``steps / (100 * E)`` so a short run
keeps the same shape (annealing over the first 20 % of training, etc.); T stays the paper's.

The schedule, the updates per batch and the rewards of each env come from its ``EnvSpec`` in
``goalrl.envs.registry.ENVS``; ``agent``, ``reward`` and ``backend`` are checked against their
registries. Torch-free: ``goalrl rl train --help`` builds its flags from this dataclass.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from goalrl.agents.registry import AGENTS
from goalrl.core.devices import check_device
from goalrl.core.flags import flag_name as flag
from goalrl.envs.registry import ENVS, Schedule, check_grid_reward

ARCHS = ("mlp", "cnn")
LOGGERS = ("csv", "tensorboard", "wandb", "none")


@dataclass
class TrainConfig:
    """One training run. ``None`` fields are filled from the paper's schedule by ``resolved()``."""

    env: str = "navigation"
    """task (goalrl.envs.registry.ENVS)"""
    size: int = 5
    """gridworld side (navigation; at most 64: a 64 x 64 grid's replay memory is ~1 GB)"""
    blocks: int = 2
    """number of blocks (stacking)"""
    agent: str = "gdqn"
    """gdqn (state + goal) or dqn (state only)"""
    reward: str = "sparse"
    """sparse, overlap (OR), distance (DT) or placement (ours, stacking only)"""
    her: bool = False
    """hindsight relabelling ('future' strategy) through HERReplayBuffer"""
    her_ratio: float = 0.8
    """fraction of each batch relabelled when her is on"""
    backend: str = "grid"
    """stability backend of the stacking env (training)"""
    judge: str | None = None
    """stability backend of the test epochs (stacking; None: the training backend); when it differs,
    the final policy is also tested under the training backend (results.json final_judged)"""
    pool: str = "v1"
    """target pool version (stacking, goalrl.envs.targets.POOLS): v1 (goal-free ceiling 0.25 / 0.20
    / 0.17 for 2 / 3 / 4 blocks) or v0 (the first pools)"""
    steps: int | None = None
    """total training steps, rescaling the schedule (None: epochs * the paper's epoch size); the
    replay memory they imply (6 bytes per grid cell per transition) must fit in 16 GiB"""
    epochs: int = 100
    """training epochs, each followed by a greedy test epoch"""
    epoch_steps: int | None = None
    """env steps per training epoch, E (None: from steps)"""
    test_steps: int | None = None
    """env steps per test epoch, T (None: the paper's)"""
    buffer_size: int | None = None
    """replay memory in transitions (None: the paper's, scaled by steps); at most 16 GiB of them"""
    anneal_epochs: int = 20
    """epochs over which epsilon goes from eps_start to eps_end"""
    eps_start: float = 1.0
    """initial exploration epsilon"""
    eps_end: float = 0.1
    """final exploration epsilon"""
    n_envs: int = 64
    """envs stepped together in one collector batch"""
    frames_per_batch: int = 256
    """env steps per collector iteration (a multiple of n_envs; the CLI's default is 4 * n_envs)"""
    updates_per_batch: int | None = None
    """learner steps per collector batch (None: the env's, navigation 4, stacking 16)"""
    batch_size: int = 128
    """transitions per learner step"""
    learning_starts: int | None = None
    """env steps before the first update (None: steps // 100)"""
    lr: float = 1e-3
    """Adam learning rate"""
    gamma: float = 0.9
    """discount factor"""
    target_update: str = "hard"
    """hard (copy every target_period learner steps) or soft (Polyak, tau)"""
    target_period: int = 250
    """learner steps between hard target updates"""
    tau: float = 0.01
    """soft target update rate"""
    double_dqn: bool = False
    """Double DQN (ours): choose the bootstrap action with the online network, value it with the
    target network (default: the paper's max_a' Q(s', g, a'; theta^-))"""
    loss_function: str = "l2"
    """l2 (the paper's squared error) or smooth_l1"""
    arch: str = "mlp"
    """Q network: mlp (2 x 64, the paper) or cnn"""
    hidden: int = 64
    """hidden width of the Q network"""
    max_episode_steps: int | None = None
    """time limit in steps, truncating episodes (None: the env's own: none for navigation, which
    ends only at the goal as in the paper; n_blocks x (H + W) for stacking)"""
    seed: int = 0
    """seeds the networks, exploration and the envs"""
    record: str | None = None
    """.rrd file to record the best policy's test episodes to (rerun)"""
    device: str = "auto"
    """where the networks, the replay buffer and the batches live: auto (cuda when available), cpu,
    cuda; the envs step on the CPU"""
    logger: str = "csv"
    """metrics logger (TorchRL's): csv (RUN/metrics/scalars/*.csv), tensorboard, wandb or none"""
    extra: dict[str, Any] = field(default_factory=dict)
    """free-form provenance from the caller (e.g. the recipe and scale)"""

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        from goalrl.backends import available_backends
        from goalrl.envs.targets import POOLS

        spec = ENVS.get(self.env)
        AGENTS.check(self.agent)
        _choice("backend", self.backend, tuple(available_backends()))
        if self.judge is not None:
            _choice("judge", self.judge, tuple(available_backends()))
            if "backend" not in spec.options:
                raise ValueError(f"--judge picks the stability backend of the test epochs; {self.env} has none")
        _choice("pool", self.pool, tuple(sorted(POOLS)))
        _choice("arch", self.arch, ARCHS)
        _choice("logger", self.logger, LOGGERS)
        check_device(self.device)
        spec.check_reward(self.env, self.reward)
        if self.her:
            check_grid_reward(self.reward)
        _check_ranges(self)
        if self.steps is not None and self.steps < self.epochs:
            raise ValueError(f"--steps must be >= epochs ({self.epochs}), got {self.steps}")
        _check_replay_memory(self)
        if self.frames_per_batch % self.n_envs:
            raise ValueError(
                f"frames_per_batch ({self.frames_per_batch}) must be a multiple of n_envs ({self.n_envs})"
            )

    def resolved(self) -> TrainConfig:
        """A copy with the schedule (E, T, memory, learning_starts) filled in."""
        self.validate()
        return self._filled()

    def _filled(self) -> TrainConfig:
        """``resolved()`` of a config whose ranges were checked (``validate`` uses it)."""
        spec = ENVS.get(self.env)
        paper_e, paper_t, paper_mem = paper_schedule(self)
        paper_steps = paper_e * self.epochs
        steps = self.steps if self.steps is not None else paper_steps
        scale = steps / paper_steps
        epoch_steps = self.epoch_steps or max(1, round(steps / self.epochs))
        return dataclasses.replace(
            self,
            steps=epoch_steps * self.epochs,
            epoch_steps=epoch_steps,
            test_steps=self.test_steps or paper_t,
            buffer_size=self.buffer_size or max(self.batch_size, round(paper_mem * scale)),
            updates_per_batch=self.updates_per_batch or spec.updates_per_batch,
            learning_starts=(
                self.learning_starts if self.learning_starts is not None else steps // 100
            ),
        )

    @property
    def anneal_steps(self) -> int:
        """Env steps over which epsilon goes from eps_start to eps_end."""
        return self.anneal_epochs * int(self.epoch_steps or 0)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def config_difference(old: dict[str, Any], now: dict[str, Any]) -> str | None:
    """The first field (by name) in which the config dict ``old`` of a run differs from ``now``
    (``to_dict`` of a resolved config), said as ``NAME X, not Y`` with ``now``'s value first;
    None when they are the same. A field added since ``old`` was written matches when ``now``
    keeps its default (the rule of run reuse, ``goalrl.experiments.runs.cached_result``)."""
    defaults = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    now = {k: v for k, v in now.items() if k in old or v != defaults.get(k, dataclasses.MISSING)}
    for name in sorted(set(old) | set(now)):
        if name not in now:
            return f"{name}: not a field of this version's config"
        if old.get(name, dataclasses.MISSING) != now[name]:
            was = old.get(name, "unset")
            return f"{flag(name)} {now[name]}, not {was}"
    return None


def paper_schedule(cfg: TrainConfig) -> Schedule:
    """(epoch steps E, test steps T, memory) of the paper for the env of ``cfg``."""
    return ENVS.get(cfg.env).schedule(cfg)


def from_dict(data: dict[str, Any]) -> TrainConfig:
    """Inverse of ``to_dict`` (of ``upgrade_legacy(data)``); unknown keys are an error."""
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"unknown TrainConfig keys: {', '.join(unknown)}")
    return TrainConfig(**upgrade_legacy(data))


def upgrade_legacy(data: dict[str, Any]) -> dict[str, Any]:
    """A config dict with the values it meant when it was written.

    A config without ``pool`` predates issue 17: it ran on the v0 pools and, for navigation, ``None``
    for ``max_episode_steps`` meant the time limit of 4 x size steps (now: none).
    """
    if "pool" in data:
        return data
    from goalrl.envs.registry import V0_STEPS_PER_CELL

    out = {**data, "pool": "v0"}
    if out.get("env") == "navigation" and out.get("max_episode_steps") is None:
        out["max_episode_steps"] = V0_STEPS_PER_CELL * int(out.get("size", 5))
    return out


# the smallest value of each numeric field (an optional field may also be None)
_AT_LEAST = {"size": 2, "epochs": 1, "n_envs": 1, "frames_per_batch": 1, "batch_size": 1,
             "hidden": 1, "target_period": 1, "anneal_epochs": 0, "epoch_steps": 1, "test_steps": 1,
             "buffer_size": 1, "updates_per_batch": 1, "learning_starts": 0, "max_episode_steps": 1}
_AT_MOST = {"size": 64}  # a 64 x 64 grid: the paper's 30 000-transition replay memory is ~0.7 GB
REPLAY_BYTES_PER_CELL = 6  # uint8 grids per transition: observation, desired and achieved goal, x2 (next)
REPLAY_BYTES_EXTRA = 320  # action, reward, flags, ... (measured: 60 navigation, 280 stacking)
MAX_REPLAY_BYTES = 16 << 30  # the replay memory is allocated whole on the first batch
_UNIT = {"her_ratio": (0.0, 1.0), "eps_start": (0.0, 1.0), "eps_end": (0.0, 1.0),
         "gamma": (0.0, 1.0), "tau": (0.0, 1.0)}  # fractions: in [low, high]


def _check_ranges(cfg: TrainConfig) -> None:
    """ValueError naming the flag of the first out-of-range number, the env's size or blocks, or a
    ``--record`` file that could not be written (so nothing is trained, or created, in vain)."""
    from goalrl.core.recording import check_record_path

    options = ENVS.get(cfg.env).options  # size, blocks: checked for the env that uses them
    for name, least in _AT_LEAST.items():
        value = getattr(cfg, name)
        if name == "size" and name not in options:
            continue
        if value is not None and value < least:
            raise ValueError(f"{flag(name)} must be >= {least}, got {value}")
    for name, most in _AT_MOST.items():
        if name in options and getattr(cfg, name) > most:
            raise ValueError(f"{flag(name)} must be <= {most}, got {getattr(cfg, name)}")
    for name, (low, high) in _UNIT.items():
        if not low <= getattr(cfg, name) <= high:
            raise ValueError(f"{flag(name)} must be in [{low}, {high}], got {getattr(cfg, name)}")
    if not cfg.lr > 0:
        raise ValueError(f"--lr must be > 0, got {cfg.lr}")
    if "blocks" in options:
        from goalrl.envs.targets import TARGET_POOLS

        if cfg.blocks not in TARGET_POOLS:
            sizes = ", ".join(str(k) for k in sorted(TARGET_POOLS))
            raise ValueError(f"--blocks must be one of {sizes} (the target pools), got {cfg.blocks}")
    if cfg.record is not None:
        check_record_path(cfg.record)


def replay_bytes(cfg: TrainConfig) -> int:
    """About how many bytes the replay memory of ``cfg`` takes (its grids are uint8)."""
    from goalrl.envs.targets import DEFAULT_GRID_SIZE

    h, w = (cfg.size, cfg.size) if "size" in ENVS.get(cfg.env).options else DEFAULT_GRID_SIZE
    per = REPLAY_BYTES_PER_CELL * h * w + REPLAY_BYTES_EXTRA
    return int(cfg._filled().buffer_size or 0) * per


def _check_replay_memory(cfg: TrainConfig) -> None:
    """ValueError before anything is made when the replay memory would not fit ``MAX_REPLAY_BYTES``
    (``--steps`` scales it; ``--buffer-size`` sets it)."""
    need = replay_bytes(cfg)
    if need <= MAX_REPLAY_BYTES:
        return
    size = int(cfg._filled().buffer_size or 0)
    most = size * MAX_REPLAY_BYTES // need
    if cfg.buffer_size is not None:
        cause, fix = f"--buffer-size {cfg.buffer_size}", "lower --buffer-size"
    else:
        cause = f"--steps {cfg.steps} implies a replay memory of {size} transitions, which"
        fix = "lower --steps or set --buffer-size"
    raise ValueError(f"{cause} would take {need / (1 << 30):.3g} GiB; at most {most} transitions "
                     f"({MAX_REPLAY_BYTES >> 30} GiB) fit: {fix}")


def _choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; choose one of {', '.join(choices)}")
