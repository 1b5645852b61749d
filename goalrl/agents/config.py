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
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from goalrl.envs.rewards import REWARD_NAMES, check_grid_reward

ENVS = ("navigation", "stacking")
AGENTS = ("gdqn", "dqn")
REWARDS = REWARD_NAMES  # one list: goalrl.envs.rewards
BACKENDS = ("grid", "pymunk", "pybullet")
# learner steps per collector batch of 256 env steps: one per 64 (navigation) / 16 (stacking) steps
UPDATES_PER_BATCH = {"navigation": 4, "stacking": 16}


@dataclass
class TrainConfig:
    """One training run. ``None`` fields are filled from the paper's schedule by ``resolved()``."""

    env: str = "navigation"  # navigation | stacking
    size: int = 5  # gridworld side (navigation)
    blocks: int = 2  # number of blocks (stacking)
    agent: str = "gdqn"  # gdqn (state + goal) | dqn (state only)
    reward: str = "sparse"  # sparse | overlap (OR) | distance (DT) | placement (ours); stacking
    her: bool = False  # hindsight relabelling ('future' strategy) through HERReplayBuffer
    her_ratio: float = 0.8  # fraction of each batch relabelled when her is on
    backend: str = "grid"  # stability backend of the stacking env
    steps: int | None = None  # total training steps (default: epochs * paper epoch size)
    epochs: int = 100
    epoch_steps: int | None = None  # E
    test_steps: int | None = None  # T
    buffer_size: int | None = None  # replay memory (transitions)
    anneal_epochs: int = 20
    eps_start: float = 1.0
    eps_end: float = 0.1
    n_envs: int = 64  # envs stepped together in one collector batch
    frames_per_batch: int = 256  # env steps per collector iteration (4 steps of each env)
    updates_per_batch: int | None = None  # learner steps per collector batch (navigation 4, stacking 16)
    batch_size: int = 128
    learning_starts: int | None = None  # env steps before the first update (default 1 % of steps)
    lr: float = 1e-3
    gamma: float = 0.9
    target_update: str = "hard"  # hard (every target_period learner steps) | soft
    target_period: int = 250
    tau: float = 0.01
    double_dqn: bool = True
    loss_function: str = "l2"
    arch: str = "mlp"  # mlp (2 x 64, the paper) | cnn
    hidden: int = 64
    max_episode_steps: int | None = None  # env time limit (default: the env's own)
    seed: int = 0
    record: str | None = None  # .rrd file of the last test epoch's episodes
    extra: dict[str, Any] = field(default_factory=dict)

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        _choice("env", self.env, ENVS)
        _choice("agent", self.agent, AGENTS)
        _choice("reward", self.reward, REWARDS)
        _choice("backend", self.backend, BACKENDS)
        _choice("arch", self.arch, ("mlp", "cnn"))
        if self.env == "navigation" and self.reward != "sparse":
            raise ValueError("navigation only has the sparse reward; drop --reward")
        if self.her:
            check_grid_reward(self.reward)
        if self.steps is not None and self.steps < self.epochs:
            raise ValueError(f"--steps must be >= epochs ({self.epochs}), got {self.steps}")
        if self.frames_per_batch % self.n_envs:
            raise ValueError(
                f"frames_per_batch ({self.frames_per_batch}) must be a multiple of n_envs ({self.n_envs})"
            )

    def resolved(self) -> TrainConfig:
        """A copy with the schedule (E, T, memory, learning_starts) filled in."""
        self.validate()
        paper_e, paper_t, paper_mem = paper_schedule(self.env, self.size)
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
            updates_per_batch=self.updates_per_batch or UPDATES_PER_BATCH[self.env],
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


def paper_schedule(env: str, size: int) -> tuple[int, int, int]:
    """(epoch steps E, test steps T, memory) of the paper for an env."""
    if env == "stacking":
        return 10_000, 1_000, 200_000
    if size <= 5:
        return 1_000, 100, 20_000
    return 3_000, 100, 30_000


def from_dict(data: dict[str, Any]) -> TrainConfig:
    """Inverse of ``to_dict``; unknown keys are an error."""
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"unknown TrainConfig keys: {', '.join(unknown)}")
    return TrainConfig(**data)


def _choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; choose one of {', '.join(choices)}")
