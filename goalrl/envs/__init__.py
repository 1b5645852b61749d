"""Goal-conditioned batched TorchRL envs: gridworld navigation and target stacking.

Lazy (PEP 562): ``import goalrl.envs.registry`` (the env and reward registries, ``make_env``) loads
no torch; the env classes are imported when first named (``from goalrl.envs import TargetStackingEnv``).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from goalrl.envs.gridworld import GridNavigationEnv
    from goalrl.envs.registry import ENVS, REWARDS, EnvSpec, RewardSpec, make_env
    from goalrl.envs.stacking import TargetStackingEnv

_LAZY = {
    "GridNavigationEnv": "goalrl.envs.gridworld",
    "TargetStackingEnv": "goalrl.envs.stacking",
    "ENVS": "goalrl.envs.registry",
    "REWARDS": "goalrl.envs.registry",
    "EnvSpec": "goalrl.envs.registry",
    "RewardSpec": "goalrl.envs.registry",
    "make_env": "goalrl.envs.registry",
}

__all__ = ["ENVS", "REWARDS", "EnvSpec", "GridNavigationEnv", "RewardSpec", "TargetStackingEnv", "make_env"]


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_LAZY[name]), name)


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
