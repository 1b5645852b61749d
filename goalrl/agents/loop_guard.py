"""A greedy Q policy that does not repeat a move it already made from the same observation (ours).

A greedy policy is a function of its input. In a deterministic env whose observation is its whole
state (target stacking: the grid of placed blocks and the moving one, the goal fixed within an
episode), an episode that comes back to an observation and takes the same action again is in a
cycle it cannot leave: it ends at the time limit. That is the commonest way the unseen-targets
policies fail (``recipes/target_stacking_unseen_checkpoint.py``). ``LoopGuard`` wraps a Q actor and,
per env and episode, remembers the actions taken from each observation; when the greedy action was
already taken from the current observation, it takes the highest-valued action not yet taken from
it (the greedy one again when all were). The wrapped policy is no longer Markov, and it is an
evaluation aid: training, the paper's metrics and the reported greedy SR do not use it.

    guard = LoopGuard(load_policy(run))
    outcomes = first_outcomes(guard, env)        # any loop that calls policy(td) once per step
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.modules import QValueActor

STATE_KEY, STEPS_KEY = "observation", "episode_steps"


class LoopGuard:
    """``policy(td)`` like the wrapped actor's, with repeated (observation, action) pairs avoided.

    ``td`` is a batch ``[N]`` with ``observation`` and ``episode_steps`` (an env's memory is cleared
    when its ``episode_steps`` is 0, the first step of an episode) besides the actor's inputs.
    """

    def __init__(self, actor: QValueActor) -> None:
        self.actor = actor
        self._tried: list[dict[bytes, set[int]]] = []

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        td = self.actor(td)
        values, actions = td.get("action_value"), td.get("action").clone()
        states, steps = td.get(STATE_KEY), td.get(STEPS_KEY).reshape(-1)
        if len(self._tried) != len(actions):
            self._tried = [{} for _ in range(len(actions))]
        for i in range(len(actions)):
            if int(steps[i]) == 0:
                self._tried[i].clear()
            tried = self._tried[i].setdefault(states[i].numpy().tobytes(), set())
            actions[i] = _untried_best(values[i], tried, int(actions[i]))
            tried.add(int(actions[i]))
        td.set("action", actions)
        return td


def _untried_best(values: torch.Tensor, tried: set[int], greedy: int) -> int:
    """``greedy`` unless it was tried; else the highest-valued untried action (greedy if none)."""
    if greedy not in tried:
        return greedy
    untried = [a for a in torch.argsort(values, descending=True).tolist() if a not in tried]
    return untried[0] if untried else greedy
