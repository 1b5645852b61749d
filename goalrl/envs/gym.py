"""Gymnasium adapters over the batched TorchRL envs (N = 1: one copy of the rules) and their ids.

``import goalrl.envs.gym`` registers ``ENV_IDS``; ``gym.make(id, **kwargs)`` takes the core env's
keyword arguments (``size``, ``n_blocks``, ``reward``, ``backend``, ``grid_size``, ``max_steps``,
``seed``, ...). The time limit is the core's ``max_steps`` (reported as ``truncated``);
``gym.make(id, max_episode_steps=K)`` adds Gymnasium's TimeLimit on top as usual.

Observations are Dicts of uint8 [H, W] grids ``observation`` / ``achieved_goal`` /
``desired_goal`` (``flat=True``: [H * W] vectors, as SB3's MLP policies prefer);
``info["is_success"]`` and the core's other per-step entries are in ``info``.
``compute_reward(achieved_goal, desired_goal, info)`` is vectorized over leading dims as
Gymnasium-Robotics and SB3's HerReplayBuffer expect. The shaped stacking rewards also need the
state before the step and the step's outcome: ``info["previous_achieved_goal"]`` and
``info["outcome"]``; every stacking reward reads ``info["collision"]`` / ``info["collapse"]`` (a
failed step scores 0). Keep infos in the replay buffer, e.g. ``HerReplayBuffer(copy_info_dict=True)``.

Version History (docs/envs.md has the table):

* ``goalrl/GridNavigation-v0``: first version (0e67e71), time limit 4 x size steps.
* ``goalrl/GridNavigation-v1``: no time limit by default (the paper: the episode ends only at the
  goal); ``max_steps=K`` truncates.
* ``goalrl/TargetStacking-v0``: first version with rewards sparse / overlap / distance (0e67e71);
  faster steps with the same episodes per seed (aef6bf4, 57d4355); ``reward="placement"`` added
  (996123f) beside the unchanged earlier settings; the v0 target pools (``pool="v0"``).
* ``goalrl/TargetStacking-v1``: the v1 target pools (several targets per spawn orientation
  sequence, off centre; goal-free ceiling 0.25 / 0.18 / 0.15 for 2 / 3 / 4 blocks). Rewards per
  event in both ids: a spawn is never scored and a failed step scores 0 (before, the distance reward
  paid +1 for a collapse and -1 for a correct placement); sparse rewards are unchanged.
  ``compute_reward`` raises for placement (release events are not in the grids).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from tensordict import TensorDict

from goalrl.envs.goal_env import GRID_KEYS, GoalEnvBase
from goalrl.envs.gridworld import GridNavigationEnv
from goalrl.envs.registry import V0_STEPS_PER_CELL
from goalrl.envs.rewards import compute_reward
from goalrl.envs.stacking import TargetStackingEnv

ENV_IDS = ["goalrl/GridNavigation-v1", "goalrl/TargetStacking-v1",
           "goalrl/GridNavigation-v0", "goalrl/TargetStacking-v0"]
FAILURE_KEYS = ("collision", "collapse")  # info entries of a failed step (stacking)
_INFO_SKIP = {*GRID_KEYS, "done", "terminated", "truncated", "reward"}
AGENT_RGB, GOAL_RGB, EMPTY_RGB = (200, 140, 80), (120, 200, 120), (240, 240, 240)


class GoalGymEnv(gym.Env):
    """A Gymnasium goal env running one copy of a batched goalrl env (batch_size=[1])."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 4}
    core_class: type[GoalEnvBase]
    reward_name = "sparse"
    has_outcome = False  # the core records next/outcome (the shaped rewards read it)

    def __init__(self, render_mode: str | None = None, flat: bool = False, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; choose one of rgb_array")
        self.render_mode = render_mode
        self.core = self.core_class(batch_size=[1], **kwargs)
        self.grid_shape = tuple(self.core.observation_spec["observation"].shape[1:])
        self.flat = flat
        shape = (int(np.prod(self.grid_shape)),) if flat else self.grid_shape
        grid = spaces.Box(low=0, high=1, shape=shape, dtype=np.uint8)
        self.observation_space = spaces.Dict({k: grid for k in GRID_KEYS})
        self.action_space = spaces.Discrete(len(self.core.action_names))
        self._td: TensorDict | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self.core.set_seed(seed)
        self._td = self.core.reset()
        return self._obs(self._td), self._info(self._td, None)

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self._td is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            choices = ", ".join(f"{i}={n}" for i, n in enumerate(self.core.action_names))
            raise ValueError(f"invalid action {action!r}; choose one of {choices}")
        previous = self._obs(self._td)["achieved_goal"]
        self._td.set("action", torch.tensor([int(action)]))
        nxt = self.core.step(self._td).get("next")
        self._td = nxt.exclude("reward", "done", "terminated", "truncated")
        reward = float(nxt["reward"][0, 0])
        terminated, truncated = bool(nxt["terminated"][0, 0]), bool(nxt["truncated"][0, 0])
        return self._obs(nxt), reward, terminated, truncated, self._info(nxt, previous)

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
    ) -> np.ndarray | float:
        """Reward of reaching ``achieved_goal`` (the next state) for ``desired_goal``, [...] float32."""
        achieved = self._grids(achieved_goal)
        desired = self._grids(desired_goal)
        shaped = self.reward_name != "sparse"
        previous = _from_info(info, "previous_achieved_goal", achieved) if shaped else achieved
        outcome = _from_info(info, "outcome", achieved) if shaped and self.has_outcome else None
        r = compute_reward(self.reward_name, previous, achieved, desired, outcome=outcome,
                           failed=_failed(info, achieved.shape[:-2])).numpy()
        return float(r) if r.ndim == 0 else r

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode != "rgb_array" or self._td is None:
            return None
        state = self._td["observation"][0].numpy().astype(bool)
        goal = self._td["desired_goal"][0].numpy().astype(bool)
        img = np.empty((*state.shape, 3), dtype=np.uint8)
        img[:] = EMPTY_RGB
        img[goal] = GOAL_RGB
        img[state] = AGENT_RGB
        return np.kron(img, np.ones((16, 16, 1), dtype=np.uint8))

    def close(self) -> None:
        self.core.close(raise_if_closed=False)

    def _grids(self, value: np.ndarray) -> torch.Tensor:
        """[..., H, W] tensor of grids given as [..., H, W] (or [..., H*W] when ``flat``)."""
        arr = torch.as_tensor(np.asarray(value))
        return arr.reshape(*arr.shape[:-1], *self.grid_shape) if self.flat else arr

    def _obs(self, td: TensorDict) -> dict[str, np.ndarray]:
        shape = (-1,) if self.flat else self.grid_shape
        return {k: td[k][0].numpy().reshape(shape).copy() for k in GRID_KEYS}

    def _info(self, td: TensorDict, previous: np.ndarray | None) -> dict[str, Any]:
        info: dict[str, Any] = {}
        for key in td.keys():  # noqa: SIM118 (iterating a TensorDict walks its batch)
            if isinstance(key, str) and key not in _INFO_SKIP and key != "action":
                value = td[key][0]
                info[key] = value.item() if value.numel() == 1 else value.numpy().copy()
        if previous is not None:
            info["previous_achieved_goal"] = previous
        return info


def _infos(info: Any) -> list[Any]:
    """One info dict or a sequence of them, as a list."""
    return [info] if isinstance(info, Mapping) else list(info if isinstance(info, Sequence | np.ndarray) else [])


def _from_info(info: Any, key: str, achieved: torch.Tensor) -> torch.Tensor:
    """Stack the grids ``info[key]`` of one info dict or a sequence of them, shaped as ``achieved``."""
    try:
        grids = np.stack([i[key] for i in _infos(info)])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(
            f"shaped rewards need info[{key!r}] for every transition "
            "(keep infos in the replay buffer, e.g. HerReplayBuffer(copy_info_dict=True))"
        ) from exc
    return torch.as_tensor(grids).reshape(achieved.shape)


def _failed(info: Any, shape: torch.Size) -> torch.Tensor | None:
    """bool [...]: the transitions whose info says they failed; None when infos carry no flags."""
    infos = _infos(info)
    if not infos or not all(isinstance(i, Mapping) and all(k in i for k in FAILURE_KEYS) for i in infos):
        return None
    flags = [any(bool(i[k]) for k in FAILURE_KEYS) for i in infos]
    return torch.tensor(flags, dtype=torch.bool).reshape(shape)


class GridNavigationGymEnv(GoalGymEnv):
    """Gymnasium ``goalrl/GridNavigation-v1``: GridNavigationEnv at N = 1 (see its docstring)."""

    core_class = GridNavigationEnv


class GridNavigationGymEnvV0(GridNavigationGymEnv):
    """Gymnasium ``goalrl/GridNavigation-v0``: as v1 with the old default time limit of 4 x size."""

    def __init__(self, render_mode: str | None = None, flat: bool = False, **kwargs: Any) -> None:
        kwargs.setdefault("max_steps", V0_STEPS_PER_CELL * int(kwargs.get("size", 5)))
        super().__init__(render_mode=render_mode, flat=flat, **kwargs)


class TargetStackingGymEnv(GoalGymEnv):
    """Gymnasium ``goalrl/TargetStacking-v1`` (``-v0``: ``pool="v0"``): TargetStackingEnv at N = 1."""

    core_class = TargetStackingEnv
    has_outcome = True

    def __init__(self, render_mode: str | None = None, flat: bool = False, **kwargs: Any) -> None:
        super().__init__(render_mode=render_mode, flat=flat, **kwargs)
        self.reward_name = self.core.reward_name  # type: ignore[attr-defined]


_ENTRY_POINTS: dict[str, tuple[type[GoalGymEnv], dict[str, Any]]] = {
    "goalrl/GridNavigation-v1": (GridNavigationGymEnv, {}),
    "goalrl/TargetStacking-v1": (TargetStackingGymEnv, {}),
    "goalrl/GridNavigation-v0": (GridNavigationGymEnvV0, {}),
    "goalrl/TargetStacking-v0": (TargetStackingGymEnv, {"pool": "v0"}),
}

for _env_id in ENV_IDS:
    if _env_id not in gym.registry:
        _entry, _kwargs = _ENTRY_POINTS[_env_id]
        gym.register(id=_env_id, entry_point=_entry, kwargs=_kwargs)
