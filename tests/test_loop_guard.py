"""goalrl.agents.loop_guard: a greedy policy that cycles is made to leave the cycle."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torchrl.data import Categorical
from torchrl.modules import QValueActor

from goalrl.agents.loop_guard import LoopGuard, _untried_best
from goalrl.envs import make_env
from goalrl.envs.rollouts import first_outcomes
from goalrl.envs.stacking import DOWN, LEFT, RIGHT


def _oscillating_actor() -> QValueActor:
    """Right on even steps, left on odd ones, down always second best: a two-step cycle."""

    def values(steps: torch.Tensor) -> torch.Tensor:
        even = (steps.reshape(-1) % 2 == 0).unsqueeze(-1)
        q = torch.zeros(len(even), 3)
        q[:, DOWN] = 1.0
        return torch.where(even, q.index_fill(1, torch.tensor([RIGHT]), 2.0),
                           q.index_fill(1, torch.tensor([LEFT]), 2.0))

    module = TensorDictModule(values, in_keys=["episode_steps"], out_keys=["action_value"])
    return QValueActor(module, spec=Categorical(3), action_space="categorical")


def _env():
    return make_env("stacking", n_blocks=2, batch_size=[4], seed=0)


def test_a_cycling_greedy_policy_times_out_and_the_guard_leaves_the_cycle() -> None:
    assert first_outcomes(_oscillating_actor(), _env()) == ["truncated"] * 4
    guarded = first_outcomes(LoopGuard(_oscillating_actor()), _env())
    assert "truncated" not in guarded


def test_the_guard_forgets_at_the_start_of_an_episode() -> None:
    guard = LoopGuard(_oscillating_actor())
    first_outcomes(guard, _env())  # it went right from the first observation, and came back to it
    again = guard(_env().reset())  # the same first observation, a new episode
    assert again["action"].tolist() == [RIGHT] * 4


def test_untried_best_takes_the_highest_valued_untried_action() -> None:
    values = torch.tensor([0.5, 3.0, 1.0])
    assert _untried_best(values, set(), 1) == 1
    assert _untried_best(values, {1}, 1) == 2
    assert _untried_best(values, {1, 2}, 1) == 0
    assert _untried_best(values, {0, 1, 2}, 1) == 1  # all tried: greedy
