"""Goal-conditioned gridworld navigation (the paper's "Toy Example with Goal Integration").

Each episode draws a random start and a different random goal on a ``size x size`` grid; the
agent moves left/right/up/down one cell a step, a move off the grid leaves it in place, reaching
the goal pays +1 and terminates the episode. As in the paper the episode ends only there; a
``max_steps`` time limit (truncation) is an option (``goalrl/GridNavigation-v0`` had 4 x size).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Composite

from goalrl.envs.goal_env import GoalEnvBase, count_spec, flag_spec, grid_spec

# (row, column) offsets of the actions, indexed by action value.
MOVES = torch.tensor([[0, -1], [0, 1], [-1, 0], [1, 0]], dtype=torch.int64)


class GridNavigationEnv(GoalEnvBase):
    """Batched navigation to a random goal on a ``size x size`` grid (registered as ``navigation``).

    ## Description

    The paper's "Toy Example with Goal Integration": every episode draws a random start and a
    different random goal cell; the agent walks to the goal one cell a step. A goal-conditioned
    agent (GDQN) sees the goal grid beside the state grid; one model serves every goal of a size.
    ``batch_size=[N]`` episodes are stepped at once with torch ops (TorchRL ``EnvBase``, CPU);
    finished envs are reset through TorchRL's ``"_reset"`` mask, so a ``Collector`` auto-resets.
    The Gymnasium ids ``goalrl/GridNavigation-v1`` / ``-v0`` run one copy (``goalrl.envs.gym``).

    ## Action Space

    ``Categorical(4)``, int64 [N]: 0 left, 1 right, 2 up, 3 down (one cell; row 0 is the top).
    A move off the grid leaves the agent in place. A value out of range raises ``ValueError:
    invalid action 4; choose one of 0=left, 1=right, 2=up, 3=down``; a float tensor raises
    ``ValueError: action must be an integer tensor, ...``.

    ## Observation Space

    A TensorDict with batch size [N] (H = W = ``size``; ``next/...`` after a step):

    | key | shape, dtype | meaning |
    |---|---|---|
    | ``observation`` | [N, H, W] uint8 (``Binary``) | one-hot of the agent's cell |
    | ``achieved_goal`` | [N, H, W] uint8 | the same grid (the state as a goal) |
    | ``desired_goal`` | [N, H, W] uint8 | one-hot of the goal cell |
    | ``is_success`` | [N, 1] bool | the agent reached the goal on this step |
    | ``shortest_path`` | [N, 1] int64 | Manhattan distance start -> goal, fixed per episode |
    | ``episode_steps`` | [N, 1] int64 | steps taken in the episode |
    | ``done``, ``terminated``, ``truncated`` | [N, 1] bool | the done spec |
    | ``next/reward`` | [N, 1] float32 | the reward spec (``Unbounded``) |

    ## Rewards

    +1.0 on the step that reaches the goal, else 0.0 (the paper: "The agent only receive reward +1
    when reaching the current goal"); equal to ``goalrl.envs.rewards.sparse_reward`` of the grids,
    so hindsight relabelling can recompute it. The paper's SR counts an episode as a success only
    when it reaches the goal in ``shortest_path`` steps (``goalrl.agents.epochs``).

    ## Starting State

    Start uniform over the ``size * size`` cells; goal uniform over the other ``size * size - 1``
    cells (never the start), both from the env's own ``torch.Generator``; ``episode_steps`` 0.

    ## Episode End

    Terminated when the agent reaches the goal, and only there, as in the paper ("The episode only
    terminates once the agent reaches the goal"). Truncated after ``max_steps`` steps when it is
    set (an option, off by default; ``goalrl/GridNavigation-v0`` sets 4 x size).

    ## Arguments

    ``GridNavigationEnv(size=5, batch_size=(1,), max_steps=None, seed=None)``

    * ``size``: side of the square grid, >= 2 (the paper uses 5 and 7).
    * ``batch_size``: ``[N]`` (or an int), the number of envs stepped at once, N >= 1.
    * ``max_steps``: time limit in steps (truncation), >= 1; None (default): none, the episode ends
      only at the goal (the paper).
    * ``seed``: seed of the env's generator (fresh entropy when None); the same seed gives the same
      episodes. ``make_env("navigation", size=..., max_steps=...)`` builds it by name.

    ## Version History

    The versions are those of the Gymnasium ids (``goalrl.envs.gym``, docs/envs.md):

    * v1 (18cff9b, issue 17): no time limit by default; ``max_steps=K`` truncates.
    * v0 (0e67e71, the first registered id; the batched env itself from f6051f0): truncated after
      4 x size steps by default.
    """

    _action_names = ("left", "right", "up", "down")

    def __init__(
        self,
        size: int = 5,
        batch_size: int | Sequence[int] | torch.Size = (1,),
        max_steps: int | None = None,
        seed: int | None = None,
    ) -> None:
        if size < 2:
            raise ValueError(f"size must be >= 2 (start and goal must differ), got {size}")
        super().__init__(batch_size, seed)
        self.size = int(size)
        self.max_steps = None if max_steps is None else int(max_steps)
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1 or None (no time limit), got {self.max_steps}")
        self.observation_spec = self._make_observation_spec()
        n = self.n_envs
        self.pos = torch.zeros(n, 2, dtype=torch.int64)
        self.goal = torch.zeros(n, 2, dtype=torch.int64)
        self.steps = torch.zeros(n, dtype=torch.int64)
        self.shortest = torch.zeros(n, dtype=torch.int64)

    def _make_observation_spec(self) -> Composite:
        b, s = self.batch_size, self.size
        return Composite(
            observation=grid_spec(b, s, s),
            achieved_goal=grid_spec(b, s, s),
            desired_goal=grid_spec(b, s, s),
            is_success=flag_spec(b),
            shortest_path=count_spec(b),
            episode_steps=count_spec(b),
            shape=b,
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = self.reset_mask(tensordict)
        k = int(mask.sum())
        if k:
            cells = self.size * self.size
            start = self.randint(cells, k)
            # goal uniform over the other cells: shift by 1 .. cells-1 (mod cells)
            goal = (start + 1 + self.randint(cells - 1, k)) % cells
            self.pos[mask] = torch.stack((start // self.size, start % self.size), dim=1)
            self.goal[mask] = torch.stack((goal // self.size, goal % self.size), dim=1)
            self.steps[mask] = 0
            self.shortest[mask] = (self.pos[mask] - self.goal[mask]).abs().sum(dim=1)
        success = torch.zeros(self.n_envs, dtype=torch.bool)
        return self._observe(success)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self.read_action(tensordict)
        self.pos = (self.pos + MOVES[action]).clamp_(0, self.size - 1)
        self.steps += 1
        success = (self.pos == self.goal).all(dim=1)
        out = self._observe(success)
        limit = self.max_steps if self.max_steps is not None else torch.iinfo(torch.int64).max
        truncated = (self.steps >= limit) & ~success
        out.set("reward", success.to(torch.float32).unsqueeze(1))
        out.set("terminated", success.unsqueeze(1))
        out.set("truncated", truncated.unsqueeze(1))
        out.set("done", (success | truncated).unsqueeze(1))
        return out

    def _observe(self, success: torch.Tensor) -> TensorDict:
        agent = self._one_hot(self.pos)
        return TensorDict(
            {
                "observation": agent,
                "achieved_goal": agent.clone(),
                "desired_goal": self._one_hot(self.goal),
                "is_success": success.unsqueeze(1),
                "shortest_path": self.shortest.unsqueeze(1).clone(),
                "episode_steps": self.steps.unsqueeze(1).clone(),
            },
            batch_size=self.batch_size,
        )

    def _one_hot(self, cell: torch.Tensor) -> torch.Tensor:
        """uint8 [N, size, size] with a 1 at each env's (row, column) ``cell`` [N, 2]."""
        flat = cell[:, 0] * self.size + cell[:, 1]
        grid = torch.zeros(self.n_envs, self.size * self.size, dtype=torch.uint8)
        grid.scatter_(1, flat.unsqueeze(1), 1)
        return grid.view(self.n_envs, self.size, self.size)
