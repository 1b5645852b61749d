"""Goal-parameterized Q networks: Q(s, g, .) for GDQN and Q(s, .) for DQN.

The paper's Q function is an MLP with 2 hidden layers of 64 ReLU units over the concatenation of the
flattened state grid and the flattened goal grid ("GDQN"); DQN is the same network with the goal
input left out. A small CNN over the two grids stacked as channels is the image-goal option.

Inputs are the env's uint8 grids ``observation`` and ``desired_goal`` of shape ``[*B, H, W]``; they
are cast to float inside the network so replay buffers keep storing uint8. Output: ``[*B, A]``.
"""

from __future__ import annotations

from typing import Any, Literal

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn
from torchrl.data import Categorical
from torchrl.modules import QValueActor

Arch = Literal["mlp", "cnn"]
STATE_KEY = "observation"
GOAL_KEY = "desired_goal"


class GoalQNet(nn.Module):
    """Q values for every action from a state grid and (optionally) a goal grid.

    Args:
        grid_shape: ``(H, W)`` of the grids.
        n_actions: number of discrete actions A.
        use_goal: ``True`` for GDQN (state + goal), ``False`` for DQN (state only).
        arch: ``"mlp"`` (the paper: 2 x 64 ReLU) or ``"cnn"`` (3x3 convs, then 64 ReLU).
        hidden: hidden width (64 in the paper).
    """

    def __init__(
        self,
        grid_shape: tuple[int, int],
        n_actions: int,
        *,
        use_goal: bool = True,
        arch: Arch = "mlp",
        hidden: int = 64,
    ) -> None:
        super().__init__()
        if arch not in ("mlp", "cnn"):
            raise ValueError(f"unknown network arch {arch!r}; expected 'mlp' or 'cnn'")
        self.grid_shape = tuple(grid_shape)
        self.use_goal = use_goal
        self.arch = arch
        channels = 2 if use_goal else 1
        if arch == "mlp":
            self.body = _mlp(channels * grid_shape[0] * grid_shape[1], hidden, n_actions)
        else:
            self.body = _cnn(channels, grid_shape, hidden, n_actions)

    def forward(self, state: Tensor, goal: Tensor | None = None) -> Tensor:
        """``state``, ``goal``: ``[*B, H, W]`` (any dtype) -> Q values ``[*B, A]`` float32."""
        if self.use_goal and goal is None:
            raise ValueError("GDQN network needs a goal input (desired_goal)")
        grids = [state] if goal is None or not self.use_goal else [state, goal]
        x = torch.stack([g.to(torch.float32) for g in grids], dim=-3)  # [*B, C, H, W]
        batch = x.shape[:-3]
        x = x.reshape(-1, *x.shape[-3:])
        if self.arch == "mlp":
            x = x.flatten(1)
        return self.body(x).reshape(*batch, -1)


def _mlp(n_in: int, hidden: int, n_out: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, n_out)
    )


def _cnn(channels: int, grid_shape: tuple[int, int], hidden: int, n_out: int) -> nn.Sequential:
    h, w = grid_shape
    return nn.Sequential(
        nn.Conv2d(channels, 32, 3, padding=1),
        nn.ReLU(),
        nn.Conv2d(32, 32, 3, padding=1),
        nn.ReLU(),
        nn.Flatten(1),
        nn.Linear(32 * h * w, hidden),
        nn.ReLU(),
        nn.Linear(hidden, n_out),
    )


def make_qvalue_actor(
    grid_shape: tuple[int, int],
    n_actions: int,
    *,
    use_goal: bool = True,
    arch: Arch = "mlp",
    hidden: int = 64,
) -> QValueActor:
    """A TorchRL ``QValueActor`` reading ``observation`` (+ ``desired_goal`` for GDQN).

    Writes ``action_value`` ``[*B, A]``, ``action`` ``[*B]`` (int64, greedy) and
    ``chosen_action_value`` ``[*B, 1]``.
    """
    net = GoalQNet(grid_shape, n_actions, use_goal=use_goal, arch=arch, hidden=hidden)
    in_keys: list[Any] = [STATE_KEY, GOAL_KEY] if use_goal else [STATE_KEY]
    module = TensorDictModule(net, in_keys=in_keys, out_keys=["action_value"])
    return QValueActor(module, spec=Categorical(n_actions), action_space="categorical")
