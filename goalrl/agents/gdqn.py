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

from typing import Literal

from torchrl.modules import QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate, ValueEstimators
from torchrl.objectives.utils import TargetNetUpdater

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
