"""GDQNLoss: the goal-parameterized DQN loss as a TorchRL ``LossModule``.

The paper's loss (section "Learning Goal-Parameterized Policies")::

    L_Q = E[(R + gamma * max_a' Q(s', g, a'; theta^-) - Q(s, g, a; theta))^2]

This is TorchRL's ``DQNLoss`` with a Q network that also reads ``desired_goal`` (and
``("next", "desired_goal")`` for the bootstrap); DQN is the same loss over a network without the goal
input. Target parameters come from ``convert_to_functional`` (inside ``DQNLoss``), the bootstrap from
``TD0Estimator``, and the target refresh from ``HardUpdate`` (every C learner steps, the paper) or
``SoftUpdate`` (Polyak, an option). Only ``terminated`` stops bootstrapping: a time-limit
``truncated`` transition is bootstrapped through, as it must be for a time-unaware Q function.
"""

from __future__ import annotations

import copy
from typing import Any, Literal

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torch import Tensor
from torchrl.modules import QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate, ValueEstimators
from torchrl.objectives.utils import TargetNetUpdater, distance_loss

from goalrl.agents.networks import GOAL_KEY

UpdateMode = Literal["hard", "soft"]


class GDQNLoss(DQNLoss):
    """TD(0) loss of a (goal-parameterized) Q actor against its target copy.

    Args:
        actor: a ``QValueActor`` from ``goalrl.agents.networks.make_qvalue_actor``; GDQN when its
            ``in_keys`` hold ``desired_goal``, DQN otherwise.
        gamma: discount factor.
        double_dqn: choose a' with the online network, evaluate it with the target network.
        loss_function: ``"l2"`` (the paper's squared error) or ``"smooth_l1"`` (Huber).

    Input TensorDict ``[B]``: ``observation``, ``desired_goal`` (GDQN), ``action`` ``[B]`` int64,
    and under ``next``: the same observations, ``reward`` ``[B, 1]``, ``done`` / ``terminated``
    ``[B, 1]`` bool. Output: TensorDict with the scalar ``loss``; ``td_error`` is written in place.
    """

    def __init__(
        self,
        actor: QValueActor,
        *,
        gamma: float = 0.99,
        double_dqn: bool = False,
        loss_function: str = "l2",
    ) -> None:
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        super().__init__(
            actor,
            loss_function=loss_function,
            delay_value=True,
            double_dqn=double_dqn,
            action_space="categorical",
        )
        self.gamma = gamma
        self.make_value_estimator(ValueEstimators.TD0, gamma=gamma)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """The loss of a replay batch: ``DQNLoss.forward``'s arithmetic, op for op, on the plain
        Q network (bit-identical loss, gradients and ``td_error``; ``tests/test_agents_loss.py`` pins it),
        without the TensorDict plumbing around each of its calls, which costs 10 times the
        arithmetic of the paper's 2 x 64 MLP. Batches with loss masks or priority weights, and Q
        actors that are not a plain ``make_qvalue_actor`` one, go through ``DQNLoss.forward``."""
        net = self._plain_net()
        if net is None or any(tensordict.get(k, None) is not None for k in self._special_keys()):
            return super().forward(tensordict)
        keys = self.value_network.in_keys
        inputs = [tensordict.get(k) for k in keys]
        next_inputs = [tensordict.get(("next", k)) for k in keys]
        q = net(*inputs)
        pred = torch.gather(q, -1, tensordict.get(self.tensor_keys.action).unsqueeze(-1)).squeeze(-1)
        with torch.no_grad():
            target = self._bootstrap(net, inputs, next_inputs, tensordict).squeeze(-1)
            tensordict.set(self.tensor_keys.priority, (pred - target).pow(2).unsqueeze(-1), inplace=True)
        loss = distance_loss(pred, target, self.loss_function).mean()
        return TensorDict(loss=loss)

    def _bootstrap(
        self, net: torch.nn.Module, inputs: list[Tensor], next_inputs: list[Tensor], td: TensorDictBase
    ) -> Tensor:
        """[B, 1]: r + gamma * (1 - terminated) * Q(s', g, a'; theta^-), as ``TD0Estimator``."""
        next_q = self._target_net()(*next_inputs)
        if self.double_dqn:
            with torch.no_grad():
                chosen = net(*next_inputs).argmax(-1, keepdim=True)
            next_value = torch.gather(next_q, -1, chosen)
        else:
            next_value = next_q.max(-1, keepdim=True).values
        not_terminated = (~td.get(("next", self.tensor_keys.terminated))).int()
        return td.get(("next", self.tensor_keys.reward)) + self.value_estimator.gamma * not_terminated * next_value

    def _plain_net(self) -> torch.nn.Module | None:
        """The Q network of a ``make_qvalue_actor`` actor (in_keys straight to ``action_value``)."""
        first = self.value_network.module[0]
        plain = (isinstance(first, TensorDictModule) and list(first.in_keys) == list(self.value_network.in_keys)
                 and self.action_space == "categorical")
        return first.module if plain else None

    def _target_net(self) -> torch.nn.Module:
        """A copy of the Q network whose parameters are the target parameters' tensors (the target
        updaters write them in place); ``_apply`` (``.to(device)`` and the like) drops it."""
        net = self.__dict__.get("_target_cache")
        if net is None:
            actor = copy.deepcopy(self.value_network)
            self.target_value_network_params.to_module(actor)
            net = self.__dict__["_target_cache"] = actor.module[0].module  # not a registered submodule
        return net

    def _apply(self, *args: Any, **kwargs: Any) -> GDQNLoss:
        self.__dict__.pop("_target_cache", None)  # the target tensors may be replaced
        return super()._apply(*args, **kwargs)

    def _special_keys(self) -> tuple[Any, ...]:
        return (*self._loss_mask_keys(), self.tensor_keys.priority_weight)

    @property
    def uses_goal(self) -> bool:
        """Whether the Q network reads ``desired_goal`` (GDQN) or not (DQN)."""
        return GOAL_KEY in self.value_network.in_keys


def make_target_updater(
    loss: GDQNLoss, *, mode: UpdateMode = "hard", period: int = 1000, tau: float = 0.005
) -> TargetNetUpdater:
    """Target-network refresh: call ``.step()`` after every optimizer step.

    ``mode="hard"`` copies the online weights every ``period`` learner steps (the paper's C);
    ``mode="soft"`` moves the target by ``tau`` toward them at every step.
    """
    if mode == "hard":
        if period < 1:
            raise ValueError(f"target update period must be >= 1, got {period}")
        return HardUpdate(loss, value_network_update_interval=period)
    if mode == "soft":
        if not 0.0 < tau <= 1.0:
            raise ValueError(f"soft update tau must be in (0, 1], got {tau}")
        return SoftUpdate(loss, tau=tau)
    raise ValueError(f"unknown target update mode {mode!r}; expected 'hard' or 'soft'")
