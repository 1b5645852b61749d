"""Goal-conditioned batched TorchRL envs: gridworld navigation and target stacking."""

from goalrl.envs.gridworld import GridNavigationEnv

__all__ = ["GridNavigationEnv"]
