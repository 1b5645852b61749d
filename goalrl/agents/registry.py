"""The agent registry (torch-free): which Q network inputs an agent name stands for.

``AGENTS`` maps a name to an ``AgentSpec``; the trainer builds the Q network from it. Built-ins:
``gdqn`` (the paper's goal-parameterized DQN: state + goal) and ``dqn`` (state only).
"""

from __future__ import annotations

from dataclasses import dataclass

from goalrl.core.registry import Registry


@dataclass(frozen=True)
class AgentSpec:
    """A value-based agent over the env's grids."""

    use_goal: bool
    """the Q network reads ``desired_goal`` besides ``observation``"""
    description: str = ""


AGENTS: Registry[AgentSpec] = Registry("agent")
AGENTS.register("gdqn", AgentSpec(True, "goal-parameterized DQN: Q(s, g, a)"))
AGENTS.register("dqn", AgentSpec(False, "DQN without the goal: Q(s, a)"))
