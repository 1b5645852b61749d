"""The lean learner (goalrl.agents.lean): bit for bit the TensorDict path it replaces."""

from __future__ import annotations

import copy

import pytest
import torch
from tensordict import TensorDict

from goalrl.agents.config import TrainConfig
from goalrl.agents.lean import LeanSteps
from goalrl.agents.networks import make_qvalue_actor
from goalrl.agents.trainer import Learner, make_buffer

SHAPE, N_ACTIONS = (8, 12), 3  # the stacking grid of 2 blocks


def transitions(n: int, seed: int = 0) -> TensorDict:
    """``n`` replay transitions with every key the collector stores that the loss reads, and a
    few it does not."""
    gen = torch.Generator().manual_seed(seed)
    grid = lambda: torch.randint(0, 2, (n, *SHAPE), generator=gen).to(torch.uint8)  # noqa: E731
    flag = lambda p: torch.rand(n, 1, generator=gen) < p  # noqa: E731
    terminated, truncated = flag(0.2), flag(0.1)
    nxt = {"observation": grid(), "desired_goal": grid(), "achieved_goal": grid(),
           "reward": (torch.rand(n, 1, generator=gen) < 0.3).float(), "terminated": terminated,
           "truncated": truncated, "done": terminated | truncated}
    return TensorDict(observation=grid(), desired_goal=grid(), achieved_goal=grid(),
                      action=torch.randint(0, N_ACTIONS, (n,), generator=gen),
                      done=torch.zeros(n, 1, dtype=torch.bool), next=nxt, batch_size=[n])


def learners(cfg: TrainConfig) -> tuple[Learner, Learner]:
    torch.manual_seed(0)
    actor = make_qvalue_actor(SHAPE, N_ACTIONS, use_goal=cfg.agent == "gdqn", arch=cfg.arch,  # type: ignore[arg-type]
                              hidden=cfg.hidden)
    return Learner(actor, cfg, lean=False), Learner(copy.deepcopy(actor), cfg)


def tensors(learner: Learner) -> dict[str, torch.Tensor]:
    """Every tensor of a learner's state: weights, target weights, Adam's moments and steps, grads."""
    out = {f"loss.{k}": v for k, v in learner.loss.state_dict().items()}
    for i, state in learner.optim.state_dict()["state"].items():
        out |= {f"optim.{i}.{k}": v for k, v in state.items()}
    for i, p in enumerate(learner.optim.param_groups[0]["params"]):
        out[f"grad.{i}"] = p.grad
    return out


def assert_same(old: Learner, new: Learner) -> None:
    a, b = tensors(old), tensors(new)
    assert a.keys() == b.keys()
    for key in a:  # bit for bit, -0.0 and NaN payloads included
        assert a[key].dtype == b[key].dtype and a[key].shape == b[key].shape, key
        assert a[key].numpy().tobytes() == b[key].numpy().tobytes(), key
    assert old.steps == new.steps
    assert getattr(old.updater, "counter", None) == getattr(new.updater, "counter", None)


CASES = {
    "gdqn mlp": {},
    "dqn": {"agent": "dqn"},
    "double smooth_l1": {"double_dqn": True, "loss_function": "smooth_l1"},
    "soft target": {"target_update": "soft", "tau": 0.05},
    "2 x 256": {"hidden": 256},
    "cnn": {"arch": "cnn", "hidden": 16},
}


@pytest.mark.parametrize("case", list(CASES))
def test_lean_steps_are_the_tensordict_steps_bit_for_bit(case: str) -> None:
    """From Adam's first step on (its state set up inside the first run), across hard target
    copies (every 5 steps), on a buffer that is not full: weights, target weights, optimizer state,
    gradients, counters, losses and the RNG stream all the same as ``Learner.update``'s."""
    cfg = TrainConfig(env="stacking", buffer_size=4096, target_period=5, **CASES[case]).resolved()
    old, new = learners(cfg)
    buffer = make_buffer(cfg)
    buffer.extend(transitions(600))
    steps = LeanSteps.of(new, buffer)
    assert steps is not None  # the lean path runs, not the fallback
    assert (steps.by_hand is None) == (cfg.arch == "cnn")  # an MLP's backward by hand
    losses_old, losses_new = [], []
    for k in (16, 1, 7):
        rng = torch.get_rng_state()
        losses_old += old.learn(buffer, 32, k)
        after_old = torch.get_rng_state()
        torch.set_rng_state(rng)
        losses_new += new.learn(buffer, 32, k)
        assert torch.equal(after_old, torch.get_rng_state())  # the same draws, no more
        buffer.extend(transitions(100, seed=k))
    assert losses_old == losses_new and len(losses_new) == 24
    assert_same(old, new)


@pytest.mark.parametrize("hidden", [64, 256])
def test_one_target_forward_over_the_tables_minibatches(hidden: int) -> None:
    """At the tables' shapes (16 minibatches of 128 between two target copies, so the target
    network's forward runs once over 2048 rows) the lean steps are still ``Learner.update``'s."""
    cfg = TrainConfig(env="stacking", buffer_size=4096, target_period=1000, hidden=hidden).resolved()
    old, new = learners(cfg)
    buffer = make_buffer(cfg)
    buffer.extend(transitions(3000))
    for k in (16, 16):
        rng = torch.get_rng_state()
        losses_old = old.learn(buffer, 128, k)
        torch.set_rng_state(rng)
        assert new.learn(buffer, 128, k) == losses_old
    assert_same(old, new)


def test_lean_steps_resume_from_a_loaded_state() -> None:
    """A learner whose optimizer state was loaded from a state dict (as ``--resume`` does) goes on
    as the TensorDict path does."""
    cfg = TrainConfig(env="stacking", buffer_size=4096, target_period=3).resolved()
    old, new = learners(cfg)
    buffer = make_buffer(cfg)
    buffer.extend(transitions(400))
    old.learn(buffer, 32, 4)
    new.loss.load_state_dict(old.loss.state_dict())
    new.optim.load_state_dict(copy.deepcopy(old.optim.state_dict()))
    new.steps, new.updater.counter = old.steps, old.updater.counter  # type: ignore[attr-defined]
    rng = torch.get_rng_state()
    losses_old = old.learn(buffer, 32, 5)
    torch.set_rng_state(rng)
    assert new.learn(buffer, 32, 5) == losses_old
    assert_same(old, new)


def test_the_fallback_where_a_piece_is_not_plain() -> None:
    """HER buffers (relabelled on sampling) and optimizers other than plain foreach Adam take
    ``Learner.update``."""
    cfg = TrainConfig(env="stacking", buffer_size=4096).resolved()
    _, new = learners(cfg)
    buffer = make_buffer(cfg)
    assert LeanSteps.of(new, buffer) is None  # not initialised yet
    buffer.extend(transitions(200))
    assert LeanSteps.of(new, buffer) is not None
    her = make_buffer(TrainConfig(env="stacking", buffer_size=4096, her=True).resolved())
    assert LeanSteps.of(new, her) is None
    new.optim = torch.optim.SGD(new.loss.parameters(), lr=0.1)
    assert LeanSteps.of(new, buffer) is None
    assert len(new.learn(buffer, 32, 3)) == 3 and new.steps == 3


@pytest.mark.parametrize("n", [3, 5, 17, 63])
def test_elementwise_kernels_give_the_same_bits_at_every_position(n: int) -> None:
    """The flat Adam step runs each elementwise kernel once over all parameters, where Adam runs
    it per parameter: an element then sits at another offset, in the vectorised loop where it was
    in the scalar tail or back. Each kernel must give the same bits either way."""
    gen = torch.Generator().manual_seed(n)
    long = [torch.randn(4096 + n, generator=gen) for _ in range(3)]
    long[2] = long[2].abs() + 1e-3
    coef = torch.tensor(0.37)

    def kernels(a: torch.Tensor, b: torch.Tensor, c: torch.Tensor) -> list[torch.Tensor]:
        return [a.clone().lerp_(b, 1 - 0.9), c.clone().mul_(0.999).addcmul_(b, b, value=1 - 0.999),
                torch.sqrt(c).div_(0.123 ** 0.5).add_(1e-8), a.clone().addcdiv_(b, c, value=-1e-3),
                b.clone().mul_(coef)]

    whole = kernels(*long)
    for start in (0, 1, 7, 4096):  # the same elements alone: all in the scalar tail, or shifted
        part = kernels(*[t[start:start + n].clone() for t in long])
        for w, p in zip(whole, part, strict=True):
            assert torch.equal(w[start:start + n].view(torch.int32), p.view(torch.int32))
