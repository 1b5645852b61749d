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
* ``goalrl/TargetStackingUnseen-v0``: the stacking env on the random structures of
  ``goalrl.envs.random_targets`` (ours), split into train / held out by a hash of the absolute
  grid (``split_by="grid"``; a held-out structure is often a training one shifted or mirrored).
* ``goalrl/TargetStackingUnseen-v1``: the targets changed: split by a hash of the structure's
  shape up to shift and mirror (``split_by="shape"``), so no held-out shape is a training shape.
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
from goalrl.envs.random_targets import UnseenTargetStackingEnv
from goalrl.envs.registry import V0_STEPS_PER_CELL
from goalrl.envs.rewards import compute_reward
from goalrl.envs.stacking import TargetStackingEnv

ENV_IDS = ["goalrl/GridNavigation-v1", "goalrl/TargetStacking-v1",
           "goalrl/GridNavigation-v0", "goalrl/TargetStacking-v0",
           "goalrl/TargetStackingUnseen-v1", "goalrl/TargetStackingUnseen-v0"]
FAILURE_KEYS = ("collision", "collapse")  # info entries of a failed step (stacking)
_INFO_SKIP = {*GRID_KEYS, "done", "terminated", "truncated", "reward"}
AGENT_RGB, GOAL_RGB, EMPTY_RGB = (200, 140, 80), (120, 200, 120), (240, 240, 240)


class GoalGymEnv(gym.Env):
    """A Gymnasium goal env running one copy of a batched goalrl env (batch_size=[1]).

    The base of the registered adapters (``ENV_IDS``); a subclass names its ``core_class``.

    ## Description

    ``gym.Env`` over ``core_class(batch_size=[1], **kwargs)``, so the rules exist once (in the
    TorchRL env); a goal env in the Gymnasium-Robotics sense (Dict observation with
    ``achieved_goal`` / ``desired_goal``, ``compute_reward``), usable by SB3's
    ``HerReplayBuffer``. TorchRL's ``GymEnv`` can wrap it back.

    ## Action Space

    ``Discrete(len(core.action_names))``; an action outside it raises ``ValueError`` naming the
    choices. ``step`` before ``reset`` raises ``RuntimeError``.

    ## Observation Space

    ``Dict`` of ``observation``, ``achieved_goal``, ``desired_goal``, each ``Box(0, 1, (H, W),
    uint8)`` (``flat=True``: ``Box(0, 1, (H * W,), uint8)``), copies of the core's grids. ``info``
    holds the core's other entries as Python scalars or numpy arrays (navigation:
    ``is_success``, ``shortest_path``, ``episode_steps``; stacking: ``is_success``,
    ``collision``, ``collapse``, ``overlap_ratio``, ``episode_steps``, ``blocks_placed``,
    ``target_index`` and ``outcome``, a uint8 [H, W] array even when ``flat``) and, after a step,
    ``previous_achieved_goal`` (the achieved goal before it, shaped as the observation).

    ## Rewards

    The core's reward of the step, as a float. ``compute_reward(achieved_goal, desired_goal,
    info)`` recomputes it, float32 over leading dims (a float for one transition): the shaped
    rewards read ``info["previous_achieved_goal"]`` and ``info["outcome"]``, and a transition
    whose info says ``collision`` or ``collapse`` scores 0; keep infos in the replay buffer
    (``HerReplayBuffer(copy_info_dict=True)``).

    ## Starting State

    The core's. ``reset(seed=S)`` reseeds the core's generator (``core.set_seed(S)``), so the same
    seed gives the same episodes.

    ## Episode End

    The core's: ``terminated`` and ``truncated`` are its flags (the time limit is the core's
    ``max_steps``); ``gym.make(id, max_episode_steps=K)`` adds Gymnasium's ``TimeLimit`` on top.

    ## Arguments

    ``render_mode``: None or ``"rgb_array"`` (state cells (200, 140, 80), goal cells (120, 200,
    120), empty (240, 240, 240), 16 x 16 px per cell: uint8 [16 H, 16 W, 3]; ``render_fps`` 4);
    ``flat``: [H * W] vectors instead of [H, W] grids (SB3's MLP policies prefer them); every other
    keyword goes to the core env (``size``, ``n_blocks``, ``reward``, ``backend``, ``grid_size``,
    ``max_steps``, ``seed``, ...).

    ## Version History

    See the module docstring and docs/envs.md (the ids' table).
    """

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
    """Gymnasium ``goalrl/GridNavigation-v1``: GridNavigationEnv at N = 1 (see its docstring).

    ## Description

    Walk to a goal drawn anew each episode on a ``size x size`` grid (the paper's toy example).

    ## Action Space

    ``Discrete(4)``: 0 left, 1 right, 2 up, 3 down; a move off the grid leaves the agent in place.

    ## Observation Space

    ``Dict(observation, achieved_goal, desired_goal)``, each ``Box(0, 1, (size, size), uint8)``
    (``flat=True``: ``(size * size,)``): one-hot of the agent's cell (twice) and of the goal's.
    ``info``: ``is_success`` (bool), ``shortest_path`` (int, Manhattan distance start -> goal),
    ``episode_steps`` (int) and, after a step, ``previous_achieved_goal``.

    ## Rewards

    1.0 on the step that reaches the goal, else 0.0 (``compute_reward`` gives the same from
    ``achieved_goal`` / ``desired_goal``).

    ## Starting State

    Start uniform over the cells, goal uniform over the other cells.

    ## Episode End

    Terminated at the goal, and only there: no time limit by default. ``max_steps=K`` truncates
    after K steps; ``gym.make(..., max_episode_steps=K)`` adds Gymnasium's TimeLimit on top.

    ## Arguments

    ``gym.make("goalrl/GridNavigation-v1", size=5, max_steps=None, seed=None, flat=False,
    render_mode=None)``.

    ## Version History

    * v1 (18cff9b, issue 17): no time limit by default (the paper: the episode ends only at the
      goal).
    * v0 (0e67e71): truncated after 4 x size steps by default (``GridNavigationGymEnvV0``).
    """

    core_class = GridNavigationEnv


class GridNavigationGymEnvV0(GridNavigationGymEnv):
    """Gymnasium ``goalrl/GridNavigation-v0``: as v1 with the old default time limit of 4 x size.

    ## Description

    ``GridNavigationGymEnv`` (see it for the task), kept so that code written for v0 gets the
    episodes it got.

    ## Action Space

    ``Discrete(4)``: 0 left, 1 right, 2 up, 3 down.

    ## Observation Space

    As v1: ``Dict(observation, achieved_goal, desired_goal)``, each ``Box(0, 1, (size, size),
    uint8)`` (``flat=True``: ``(size * size,)``); the same ``info``.

    ## Rewards

    As v1: 1.0 on reaching the goal, else 0.0.

    ## Starting State

    As v1.

    ## Episode End

    Terminated at the goal; truncated after ``max_steps`` steps, by default 4 x ``size`` (20 on the
    default 5 x 5 grid); an explicit ``max_steps`` overrides it.

    ## Arguments

    As v1; ``max_steps`` defaults to ``V0_STEPS_PER_CELL * size`` = 4 x size.

    ## Version History

    * v0 (0e67e71): first version. Superseded by v1 (18cff9b, issue 17), which has no time limit by
      default.
    """

    def __init__(self, render_mode: str | None = None, flat: bool = False, **kwargs: Any) -> None:
        kwargs.setdefault("max_steps", V0_STEPS_PER_CELL * int(kwargs.get("size", 5)))
        super().__init__(render_mode=render_mode, flat=flat, **kwargs)


class TargetStackingGymEnv(GoalGymEnv):
    """Gymnasium ``goalrl/TargetStacking-v1`` (``-v0``: ``pool="v0"``): TargetStackingEnv at N = 1.

    ## Description

    Rebuild a target structure block by block (the paper's target stacking; see
    ``TargetStackingEnv`` for the rules: collision, release at vertical contact, stability by the
    ``backend``, collapse). ``goalrl/TargetStacking-v0`` is this class with ``pool="v0"``.

    ## Action Space

    ``Discrete(3)``: 0 left, 1 right, 2 down (one cell each).

    ## Observation Space

    ``Dict(observation, achieved_goal, desired_goal)``, each ``Box(0, 1, (H, W), uint8)``,
    (H, W) = ``grid_size`` (default (8, 12); ``flat=True``: ``(H * W,)``): the state (placed blocks
    plus the moving block, twice) and the target grid. ``info``: ``is_success``, ``collision``,
    ``collapse`` (bool), ``overlap_ratio`` (float), ``episode_steps``, ``blocks_placed``,
    ``target_index`` (int), ``outcome`` (uint8 [H, W]: the scene before the next spawn) and, after
    a step, ``previous_achieved_goal``.

    ## Rewards

    ``reward=`` "sparse" (default), "overlap", "distance" or "placement" (ours), as in
    ``TargetStackingEnv``; every reward is 0 on a failed step. ``compute_reward`` recomputes the
    first three from ``achieved_goal``, ``desired_goal`` and the infos (``previous_achieved_goal``,
    ``outcome``, ``collision``, ``collapse``) and raises for "placement", whose release events are
    not in the grids.

    ## Starting State

    A target drawn uniformly from the pool for ``n_blocks`` (v1 or v0); its first block at row 0
    and a uniformly random column; the rest of the scene empty.

    ## Episode End

    Terminated on a collision (a spawn onto the structure included), a collapse, or after the last
    block (success iff the structure equals the target); truncated after ``max_steps`` (default
    ``n_blocks * (H + W)``).

    ## Arguments

    ``gym.make("goalrl/TargetStacking-v1", n_blocks=2, backend="grid", reward="sparse",
    grid_size=(8, 12), max_steps=None, seed=None, pool="v1", flat=False, render_mode=None, ...)``:
    every ``TargetStackingEnv`` keyword is accepted.

    ## Version History

    * v1 (18cff9b, issue 17): the v1 pools (goal-free ceiling 0.25 / 0.18 / 0.15 for 2 / 3 / 4
      blocks). In both ids from then on: rewards per event (a spawn is never scored, a failed step
      scores 0; before, the distance reward paid +1 for a collapse and -1 for a correct
      placement); ``sparse`` unchanged.
    * v0 (0e67e71): the v0 pools (``pool="v0"``), rewards sparse / overlap / distance; faster steps
      with the same episodes (aef6bf4, 57d4355); ``reward="placement"`` added beside the unchanged
      settings (996123f).
    """

    core_class = TargetStackingEnv
    has_outcome = True

    def __init__(self, render_mode: str | None = None, flat: bool = False, **kwargs: Any) -> None:
        super().__init__(render_mode=render_mode, flat=flat, **kwargs)
        self.reward_name = self.core.reward_name  # type: ignore[attr-defined]


class UnseenTargetStackingGymEnv(TargetStackingGymEnv):
    """Gymnasium ``goalrl/TargetStackingUnseen-v1`` (``-v0``: ``split_by="grid"``):
    ``UnseenTargetStackingEnv`` at N = 1 (ours).

    ## Description

    ``TargetStackingGymEnv`` (same spaces, infos, rewards and episode end) on the seeded random
    structures of ``goalrl.envs.random_targets``: ``split="train"`` (default) or ``"test"`` (held
    out), ``n_blocks`` 2, 3 (default) or 4.

    ## Arguments

    ``gym.make("goalrl/TargetStackingUnseen-v1", n_blocks=3, split="train", split_by="shape",
    target_seed=0, ...)``: every ``UnseenTargetStackingEnv`` keyword is accepted.

    ## Version History

    * v1 (issue 35): the targets changed: split by a hash of each structure's canonical shape (its
      cells up to a sideways shift and a mirror), so no held-out shape is a training shape.
    * v0 (01803b1): split by a hash of the absolute grid (``split_by="grid"``): 127 of the 130
      held-out 3-block structures (113 of 152 at 4) are a training structure shifted or mirrored.
    """

    core_class: type[TargetStackingEnv] = UnseenTargetStackingEnv


_ENTRY_POINTS: dict[str, tuple[type[GoalGymEnv], dict[str, Any]]] = {
    "goalrl/GridNavigation-v1": (GridNavigationGymEnv, {}),
    "goalrl/TargetStacking-v1": (TargetStackingGymEnv, {}),
    "goalrl/GridNavigation-v0": (GridNavigationGymEnvV0, {}),
    "goalrl/TargetStacking-v0": (TargetStackingGymEnv, {"pool": "v0"}),
    "goalrl/TargetStackingUnseen-v1": (UnseenTargetStackingGymEnv, {"split_by": "shape"}),
    "goalrl/TargetStackingUnseen-v0": (UnseenTargetStackingGymEnv, {"split_by": "grid"}),
}

for _env_id in ENV_IDS:
    if _env_id not in gym.registry:
        _entry, _kwargs = _ENTRY_POINTS[_env_id]
        gym.register(id=_env_id, entry_point=_entry, kwargs=_kwargs)
