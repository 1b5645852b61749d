"""Shared plumbing of the batched goal-conditioned envs: specs, seeding, reset masks, action checks.

Every goalrl env is a TorchRL ``EnvBase`` with ``batch_size=[N]`` (N >= 1) on the CPU. Grids are
uint8 occupancy maps of shape [N, H, W] (row 0 at the top, column 0 at the left). Randomness comes
from one ``torch.Generator`` per env, seeded by ``seed`` (or ``set_seed``), so the same seed gives
the same rollouts.
"""

from __future__ import annotations

import secrets
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

GRID_KEYS = ("observation", "achieved_goal", "desired_goal")


def as_batch_size(batch_size: int | Sequence[int] | torch.Size) -> torch.Size:
    """Normalize ``batch_size`` to a one-dimensional ``torch.Size([N])`` with N >= 1."""
    size = torch.Size([batch_size]) if isinstance(batch_size, int) else torch.Size(batch_size)
    if len(size) != 1 or size[0] < 1:
        raise ValueError(f"batch_size must be [N] with N >= 1, got {list(size)}")
    return size


def grid_spec(batch: torch.Size, height: int, width: int) -> Binary:
    """Spec of one uint8 occupancy grid per env, shape [N, H, W], values 0/1."""
    return Binary(shape=(*batch, height, width), dtype=torch.uint8)


def flag_spec(batch: torch.Size) -> Binary:
    """Spec of one bool flag per env, shape [N, 1]."""
    return Binary(shape=(*batch, 1), dtype=torch.bool)


def count_spec(batch: torch.Size) -> Unbounded:
    """Spec of one int64 counter per env, shape [N, 1]."""
    return Unbounded(shape=(*batch, 1), dtype=torch.int64)


class GoalEnvBase(EnvBase):
    """Base of the goalrl envs: discrete action spec, done/reward specs, seeding, reset masks.

    Not an env by itself (no id, not registered): ``GridNavigationEnv``, ``TargetStackingEnv``
    and new tasks (tests/test_new_task.py's bit flipping) subclass it and fill in the rest.

    ## Description

    A TorchRL ``EnvBase`` with ``batch_size=[N]`` (N >= 1) on the CPU: N goal-conditioned episodes
    stepped at once. Subclasses set ``_action_names``, ``observation_spec`` and ``_reset`` /
    ``_step``. ``maybe_reset`` replaces TorchRL's masked merge by a plain update, which is valid
    because every goalrl ``_reset`` returns, for the envs it does not reset, exactly the entries
    they already hold.

    ## Action Space

    ``Categorical(len(_action_names))``, int64 [N] (``action_names`` lists them by value).
    ``read_action`` returns the action as int64 [N] and raises ``ValueError`` naming the choices
    for a value out of range (``invalid action 4; choose one of 0=left, ...``) or a float tensor.

    ## Observation Space

    Set by the subclass. The convention (``grid_spec``, ``flag_spec``, ``count_spec``): uint8
    [N, H, W] occupancy grids with values 0 / 1 (row 0 at the top, column 0 at the left) under
    ``observation``, ``achieved_goal`` and ``desired_goal`` (``GRID_KEYS``), bool [N, 1] flags
    and int64 [N, 1] counters. The base sets the rest of the specs: ``reward_spec`` float32
    [N, 1] (``Unbounded``) and ``done_spec`` with ``done``, ``terminated`` and ``truncated``,
    bool [N, 1] each.

    ## Rewards

    Set by the subclass (``goalrl.envs.registry.REWARDS`` names the rewards of the library).

    ## Starting State

    Set by the subclass's ``_reset``; ``reset_mask`` gives the envs to reset (the ``"_reset"``
    entry, else all). Randomness comes from the env's own ``torch.Generator`` (``randint``),
    seeded by ``seed``; the global torch / numpy RNGs stay untouched.

    ## Episode End

    Set by the subclass: ``terminated`` for the task's own ends, ``truncated`` for a time limit,
    ``done`` = either.

    ## Arguments

    ``GoalEnvBase(batch_size, seed)``: ``batch_size`` ``[N]`` (an int, a sequence or a
    ``torch.Size``; anything but one dimension >= 1 raises ``ValueError``); ``seed`` an int, or
    None for fresh entropy (``secrets.randbits(63)``); ``set_seed`` reseeds.

    ## Version History

    The base has no id of its own; the versions of the envs built on it are those of their
    Gymnasium ids (``goalrl.envs.gym``, docs/envs.md).
    """

    _action_names: tuple[str, ...] = ()

    def __init__(self, batch_size: int | Sequence[int] | torch.Size, seed: int | None) -> None:
        super().__init__(batch_size=as_batch_size(batch_size), device="cpu")
        self.n_envs = int(self.batch_size[0])
        self.generator = torch.Generator()
        self._set_seed(seed)
        n_actions = len(self._action_names)
        self.action_spec = Categorical(n_actions, shape=self.batch_size, dtype=torch.int64)
        self.reward_spec = Unbounded(shape=(*self.batch_size, 1), dtype=torch.float32)
        self.done_spec = Composite(
            done=flag_spec(self.batch_size),
            terminated=flag_spec(self.batch_size),
            truncated=flag_spec(self.batch_size),
            shape=self.batch_size,
        )

    @property
    def action_names(self) -> tuple[str, ...]:
        """Names of the discrete actions, indexed by action value."""
        return self._action_names

    def _set_seed(self, seed: int | None) -> None:
        if seed is None:  # fresh entropy; the global torch / numpy RNGs stay untouched
            seed = secrets.randbits(63)
        self.seed = int(seed)
        self.generator.manual_seed(self.seed)

    def reset_mask(self, tensordict: TensorDictBase | None) -> torch.Tensor:
        """Envs to reset, bool [N]: the ``"_reset"`` entry when given, else all."""
        if tensordict is None or "_reset" not in tensordict:
            return torch.ones(self.n_envs, dtype=torch.bool)
        return tensordict.get("_reset").reshape(self.n_envs).to(torch.bool)

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """``EnvBase.maybe_reset`` without the masked merge (the hot path of collectors).

        Valid because every goalrl ``_reset`` returns, for the envs it does not reset, exactly the
        entries they already hold (unchanged state; all flags False since those envs are not
        done), so a plain update equals TorchRL's ``where`` merge, at a fraction of the cost.
        """
        done = tensordict.get("done", None)
        if done is None or not bool(done.any()):
            return tensordict
        reset = TensorDict({"_reset": done.reshape(self.n_envs, 1).clone()}, batch_size=self.batch_size)
        tensordict.update(self._reset(reset))
        for key in ("done", "terminated", "truncated"):  # no env is done after this
            tensordict.set(key, torch.zeros_like(done))
        return tensordict

    def read_action(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The action as int64 [N]; ValueError naming the choices when a value is out of range."""
        action = tensordict.get("action")
        if action.dtype.is_floating_point:
            raise ValueError(f"action must be an integer tensor, got dtype {action.dtype}")
        action = action.reshape(self.n_envs).long()
        n = len(self._action_names)
        if bool(((action < 0) | (action >= n)).any()):
            bad = action[(action < 0) | (action >= n)][0].item()
            choices = ", ".join(f"{i}={name}" for i, name in enumerate(self._action_names))
            raise ValueError(f"invalid action {bad}; choose one of {choices}")
        return action

    def randint(self, high: torch.Tensor | int, size: int) -> torch.Tensor:
        """``size`` uniform integers in [0, high) (``high`` scalar or int64 [size]) from the env RNG."""
        u = torch.rand(size, generator=self.generator, dtype=torch.float64)
        return (u * high).long()
