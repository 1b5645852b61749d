"""The env and reward registries, and ``make_env``: the one place that knows which tasks exist.

Torch-free: the command line lists and validates ``--env`` / ``--reward`` from here before anything
heavy is imported; the env classes and reward functions are named ``"module:attribute"`` and
imported on first use.

``ENVS`` maps a name to an ``EnvSpec``: the env factory plus what the trainer needs to run the
paper's protocol on it (the schedule E / T / memory, learner updates per collector batch, the
rewards the env computes, which ``TrainConfig`` fields become the factory's keywords). ``REWARDS``
maps a name to a ``RewardSpec``: a function of ``(achieved, next_achieved, desired)`` grids, which
hindsight relabelling can recompute, or ``None`` for a reward the env computes from events.

A new task is one registration of each (see tests/test_new_task.py)::

    REWARDS.register("flip", RewardSpec(my_reward, "-1 a step, 0 at the goal"))
    ENVS.register("bitflip", EnvSpec(BitFlipEnv, options={"size": "n_bits", "reward": "reward"},
                                     schedule=lambda cfg: Schedule(500, 100, 5_000), rewards=None))

and then ``TrainConfig(env="bitflip", reward="flip", her=True)`` trains on it unchanged.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from goalrl.core.registry import Registry


def resolve(target: str | Callable[..., Any]) -> Callable[..., Any]:
    """``"module:attribute"`` -> the attribute (imported now); a callable is returned as is."""
    if callable(target):
        return target
    module, _, attr = target.partition(":")
    value: Any = importlib.import_module(module)
    for part in attr.split("."):
        value = getattr(value, part)
    return value


# ----------------------------------------------------------------- rewards
@dataclass(frozen=True)
class RewardSpec:
    """A reward: ``fn(achieved, next_achieved, desired) -> float32 [...]`` over grids [..., H, W].

    ``fn=None``: the env computes the reward from events a pair of grids does not show, so it cannot
    be recomputed for a relabelled goal (HER rejects it).
    """

    fn: str | Callable[..., Any] | None
    description: str = ""
    short: str | None = None
    """its name in the tables' variants (``PL``: GDQN+PL; ``""``: none, as the sparse reward's
    GDQN); None: the reward's name"""

    @property
    def recomputable(self) -> bool:
        """Whether hindsight relabelling can recompute the reward from grids."""
        return self.fn is not None


REWARDS: Registry[RewardSpec] = Registry("reward")
REWARDS.register("sparse", RewardSpec(
    "goalrl.envs.rewards:sparse_reward", "1 when the next state reproduces the target, else 0",
    short=""))
REWARDS.register("overlap", RewardSpec(
    "goalrl.envs.rewards:overlap_reward", "sparse + sign of the change of the overlap ratio (OR); "
    "0 on a failed step", short="OR"))
REWARDS.register("distance", RewardSpec(
    "goalrl.envs.rewards:distance_reward", "sparse - sign of the change of the Manhattan distance (DT); "
    "0 on a failed step", short="DT"))
REWARDS.register("placement", RewardSpec(
    None, "ours: sparse + 1 for a block released wholly inside the target, -1 otherwise (stacking); "
    "0 on a failed step", short="PL"))


def reward_short(name: str) -> str:
    """The registered reward ``name``'s short name in the tables (``PL``, ``DT``, ``OR``; ``""``
    for sparse; the name itself where it registered none)."""
    short = REWARDS.get(name).short
    return name if short is None else short


def check_reward_name(name: str) -> str:
    """Return ``name`` when it is a registered reward; ValueError naming the choices otherwise."""
    return REWARDS.check(name)


def grid_rewards() -> list[str]:
    """The rewards hindsight relabelling can recompute, sorted."""
    return [n for n in REWARDS.names() if REWARDS.get(n).recomputable]


def check_grid_reward(name: str) -> str:
    """Return ``name`` when ``compute_reward`` can recompute it from grids (HER); ValueError otherwise."""
    if not REWARDS.get(check_reward_name(name)).recomputable:
        raise ValueError(
            f"reward {name!r} scores block releases, which grids alone do not show, so it cannot be "
            f"recomputed for relabelled goals; use one of {', '.join(grid_rewards())}"
        )
    return name


def reward_function(name: str) -> Callable[..., Any]:
    """The function of a recomputable reward (imports it)."""
    return resolve(REWARDS.get(check_grid_reward(name)).fn)  # type: ignore[arg-type]


# ----------------------------------------------------------------- envs
class Schedule(NamedTuple):
    """The paper's protocol for one env: epoch steps E, test steps T, replay memory."""

    epoch_steps: int
    test_steps: int
    memory: int


@dataclass(frozen=True)
class EnvSpec:
    """A registered env: how to build it and what the trainer needs to know about it."""

    factory: str | Callable[..., Any]
    """the env class or a function (``"module:attr"`` to import it on first use), called with
    ``batch_size=[N]``, ``seed=`` and the keywords of ``options``"""
    schedule: Callable[[Any], Schedule]
    """``TrainConfig -> Schedule``: the paper's E, T and memory (scaled by ``steps``)"""
    options: Mapping[str, str] = field(default_factory=dict)
    """``TrainConfig`` field -> factory keyword (e.g. ``{"blocks": "n_blocks"}``)"""
    updates_per_batch: int = 4
    """learner steps per collector batch (of 256 env steps by default)"""
    rewards: tuple[str, ...] | None = ("sparse",)
    """the rewards the env computes; None: every recomputable reward of ``REWARDS``"""
    label: Callable[[Any], str] = lambda cfg: ""
    """``TrainConfig -> str`` naming the task variant in run titles (e.g. ``5x5``, ``2 blocks``)"""

    def kwargs(self, cfg: Any) -> dict[str, Any]:
        """The factory keywords of a ``TrainConfig``."""
        return {kw: getattr(cfg, name) for name, kw in self.options.items()}

    def check_reward(self, env: str, reward: str) -> None:
        """ValueError when the env does not compute ``reward``."""
        check_reward_name(reward)
        if self.rewards is None:
            check_grid_reward(reward)
        elif reward not in self.rewards:
            if len(self.rewards) == 1:
                raise ValueError(f"{env} only has the {self.rewards[0]} reward; drop --reward")
            raise ValueError(f"{env} has no reward {reward!r}; choose one of {', '.join(self.rewards)}")


V0_STEPS_PER_CELL = 4  # navigation's time limit before issue 17 (GridNavigation-v0): 4 x size steps


def _navigation_schedule(cfg: Any) -> Schedule:
    return Schedule(1_000, 100, 20_000) if cfg.size <= 5 else Schedule(3_000, 100, 30_000)


ENVS: Registry[EnvSpec] = Registry("env")
ENVS.register("navigation", EnvSpec(
    "goalrl.envs.gridworld:GridNavigationEnv", _navigation_schedule,
    options={"size": "size", "max_episode_steps": "max_steps"}, updates_per_batch=4,
    label=lambda cfg: f"{cfg.size}x{cfg.size}",
))
ENVS.register("stacking", EnvSpec(
    "goalrl.envs.stacking:TargetStackingEnv", lambda cfg: Schedule(10_000, 1_000, 200_000),
    options={"blocks": "n_blocks", "backend": "backend", "reward": "reward", "pool": "pool",
             "max_episode_steps": "max_steps"},
    updates_per_batch=16, rewards=("sparse", "overlap", "distance", "placement"),
    label=lambda cfg: f"{cfg.blocks} blocks",
))
# targets never seen in training (ours): the stacking spec on random structures
# (``goalrl.envs.random_targets``), its split and target seed from ``TrainConfig.extra``
ENVS.register("stacking-unseen", dataclasses.replace(
    ENVS.get("stacking"), factory="goalrl.envs.random_targets:make_unseen_env",
    options={**{k: v for k, v in ENVS.get("stacking").options.items() if k != "pool"}, "extra": "extra"},
    label=lambda cfg: f"{cfg.blocks} blocks, {cfg.extra.get('split', 'train')} structures",
))


def check_env_reward(env: str, reward: str) -> str:
    """Return ``reward`` when the registered env ``env`` computes it; ValueError otherwise."""
    ENVS.get(env).check_reward(env, reward)
    return reward


def make_env(name: str, *, batch_size: Any = (1,), seed: int | None = None, **kwargs: Any) -> Any:
    """The registered env ``name`` (a TorchRL ``EnvBase``) with ``batch_size=[N]``, ``seed`` and its
    own keywords (``size`` for navigation; ``n_blocks``, ``backend``, ``reward``, ... for stacking)."""
    return resolve(ENVS.get(name).factory)(batch_size=batch_size, seed=seed, **kwargs)


def make_env_from_config(cfg: Any, *, batch_size: Any = (1,), seed: int | None = None) -> Any:
    """``make_env`` for a ``TrainConfig`` (its env, and the fields the env spec maps to keywords)."""
    return make_env(cfg.env, batch_size=batch_size, seed=seed, **ENVS.get(cfg.env).kwargs(cfg))
