"""Goal-conditioned batched TorchRL envs: gridworld navigation and target stacking."""

from goalrl.envs.gridworld import GridNavigationEnv
from goalrl.envs.stacking import TargetStackingEnv

__all__ = ["GridNavigationEnv", "TargetStackingEnv"]
