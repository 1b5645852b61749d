"""GDQN networks and loss: the goal conditions Q, the loss equals the Bellman error by hand."""

from __future__ import annotations

import copy

import pytest
import torch
from tensordict import TensorDict

from goalrl.agents.gdqn import GDQNLoss, make_target_updater
from goalrl.agents.networks import GoalQNet, make_qvalue_actor

SHAPE, N_ACTIONS, GAMMA = (4, 5), 3, 0.9


def grids(gen: torch.Generator, b: int) -> torch.Tensor:
    return torch.randint(0, 2, (b, *SHAPE), generator=gen).to(torch.uint8)


def batch(b: int = 6, seed: int = 0) -> TensorDict:
    gen = torch.Generator().manual_seed(seed)
    goal = grids(gen, b)
    terminated = torch.tensor([[True], [False], [False], [True], [False], [False]])[:b]
    truncated = torch.tensor([[False], [True], [False], [False], [False], [True]])[:b]
    nxt = {
        "observation": grids(gen, b), "desired_goal": goal,
        "reward": torch.rand(b, 1, generator=gen), "terminated": terminated,
        "truncated": truncated, "done": terminated | truncated,
    }
    action = torch.randint(0, N_ACTIONS, (b,), generator=gen)
    return TensorDict(observation=grids(gen, b), desired_goal=goal, action=action, next=nxt, batch_size=[b])


def perturb_target(loss: GDQNLoss) -> None:
    for p in loss.target_value_network_params.values(True, True):
        p.data.add_(0.3 * torch.randn(p.shape, generator=torch.Generator().manual_seed(7)))


def q_with(loss: GDQNLoss, params, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    with params.to_module(loss.value_network):
        td = TensorDict(observation=obs, desired_goal=goal, batch_size=[obs.shape[0]])
        return loss.value_network(td)["action_value"]


@pytest.mark.parametrize("double_dqn", [False, True])
def test_loss_equals_bellman_error_by_hand(double_dqn: bool) -> None:
    torch.manual_seed(0)
    loss = GDQNLoss(make_qvalue_actor(SHAPE, N_ACTIONS), gamma=GAMMA, double_dqn=double_dqn)
    perturb_target(loss)
    data = batch()
    with torch.no_grad():
        q = q_with(loss, loss.value_network_params, data["observation"], data["desired_goal"])
        q_sa = q.gather(1, data["action"][:, None]).squeeze(1)
        nxt = data["next"]
        q_next_t = q_with(loss, loss.target_value_network_params, nxt["observation"], nxt["desired_goal"])
        if double_dqn:
            q_next_o = q_with(loss, loss.value_network_params, nxt["observation"], nxt["desired_goal"])
            boot = q_next_t.gather(1, q_next_o.argmax(1, keepdim=True)).squeeze(1)
        else:
            boot = q_next_t.max(1).values
        # only `terminated` stops bootstrapping; truncated rows (1 and 5) bootstrap
        target = nxt["reward"].squeeze(1) + GAMMA * (~nxt["terminated"].squeeze(1)).float() * boot
        expected = ((q_sa - target) ** 2).mean()
    assert loss(data)["loss"].item() == pytest.approx(expected.item(), rel=1e-5)


def test_two_goals_give_two_q_vectors() -> None:
    torch.manual_seed(0)
    net = GoalQNet(SHAPE, N_ACTIONS)
    state = torch.zeros(1, *SHAPE, dtype=torch.uint8)
    goal_a, goal_b = state.clone(), state.clone()
    goal_a[0, 0, 0], goal_b[0, 3, 4] = 1, 1
    assert not torch.allclose(net(state, goal_a), net(state, goal_b))


def test_dqn_network_ignores_the_goal_and_cnn_shapes() -> None:
    torch.manual_seed(0)
    dqn = make_qvalue_actor(SHAPE, N_ACTIONS, use_goal=False)
    assert list(dqn.in_keys) == ["observation"]
    cnn = GoalQNet(SHAPE, N_ACTIONS, arch="cnn")
    out = cnn(torch.zeros(2, 7, *SHAPE, dtype=torch.uint8), torch.ones(2, 7, *SHAPE, dtype=torch.uint8))
    assert out.shape == (2, 7, N_ACTIONS)


def test_hard_update_copies_after_period() -> None:
    loss = GDQNLoss(make_qvalue_actor(SHAPE, N_ACTIONS), gamma=GAMMA)
    updater = make_target_updater(loss, mode="hard", period=3)
    perturb_target(loss)
    online = loss.value_network_params.flatten_keys()
    target = loss.target_value_network_params.flatten_keys()
    for _ in range(2):
        updater.step()
    assert not all(torch.equal(online[k], target[k]) for k in online.keys(True, True))
    updater.step()
    assert all(torch.equal(online[k], target[k]) for k in online.keys(True, True))


def test_bad_arguments_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="unknown network arch 'rnn'; expected 'mlp' or 'cnn'"):
        GoalQNet(SHAPE, N_ACTIONS, arch="rnn")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"GDQN network needs a goal input \(desired_goal\)"):
        GoalQNet(SHAPE, N_ACTIONS)(torch.zeros(1, *SHAPE))
    loss = GDQNLoss(make_qvalue_actor(SHAPE, N_ACTIONS))
    with pytest.raises(ValueError, match="unknown target update mode 'warm'; expected 'hard' or 'soft'"):
        make_target_updater(loss, mode="warm")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"gamma must be in \[0, 1\], got 1.5"):
        GDQNLoss(make_qvalue_actor(SHAPE, N_ACTIONS), gamma=1.5)


def test_vanilla_dqn_target_by_default() -> None:
    from goalrl.agents.config import TrainConfig
    from goalrl.agents.trainer import Learner

    actor = make_qvalue_actor(SHAPE, N_ACTIONS)
    assert TrainConfig().double_dqn is False  # the paper: max_a' Q(s', g, a'; theta^-)
    assert Learner(actor, TrainConfig()).loss.double_dqn is False
    assert Learner(actor, TrainConfig(double_dqn=True)).loss.double_dqn is True


def her_batch() -> TensorDict:
    """Four hand-made transitions on 1 x 3 grids: a move, a release whose next state holds a
    spawned block, a collision (the block stays) and a collapse (the falling block leaves)."""
    g = lambda *rows: torch.tensor(rows, dtype=torch.uint8).reshape(-1, 1, 3)  # noqa: E731
    achieved = g([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0])
    next_achieved = g([0, 1, 0], [1, 1, 1], [0, 0, 1], [0, 1, 0])
    outcome = g([0, 1, 0], [0, 1, 1], [0, 0, 1], [0, 1, 0])  # the release without the spawned block
    flag = lambda *v: torch.tensor(v).reshape(-1, 1)  # noqa: E731
    nxt = {"achieved_goal": next_achieved, "outcome": outcome, "desired_goal": g(*[[0, 1, 1]] * 4),
           "collision": flag(False, False, True, False), "collapse": flag(False, False, False, True),
           "terminated": flag(False, False, True, True), "done": flag(False, False, True, True),
           "is_success": flag(False, False, False, False), "reward": torch.zeros(4, 1)}
    return TensorDict(achieved_goal=achieved, desired_goal=g(*[[0, 1, 1]] * 4), next=nxt, batch_size=[4])


def test_her_reward_fn_relabels_reward_and_terminated() -> None:
    from goalrl.agents.her import make_her_reward_fn

    td = her_batch()
    td.set("desired_goal", td["next", "outcome"].clone())  # relabel: the goal is each outcome
    assert make_her_reward_fn("sparse")(td).tolist() == [[1.0], [0.0], [0.0], [0.0]]
    assert td["next", "terminated"].squeeze(1).tolist() == [True, False, True, True]
    assert td["next", "is_success"].squeeze(1).tolist() == [True, False, False, False]
    td = her_batch()  # the goal [0, 1, 1]: overlap shaping scores the outcome, failures score 0
    assert make_her_reward_fn("overlap")(td).tolist() == [[1.0], [1.0], [0.0], [0.0]]
    assert td["next", "terminated"].squeeze(1).tolist() == [False, False, True, True]
    # distance: D = [1, 0, 0]; the spawn (cell 0 of the release's next state) and the collapse
    # (the falling block at cell 0 leaves) would pay -1 and +1 without the outcome and the flags
    assert make_her_reward_fn("distance")(her_batch()).tolist() == [[1.0], [0.0], [0.0], [0.0]]
    td = her_batch()
    td.set("desired_goal", td["next", "achieved_goal"].clone())  # the goal is the next state
    assert make_her_reward_fn("sparse")(td).tolist() == [[1.0], [1.0], [0.0], [0.0]]  # failures reach none
    assert td["next", "terminated"].squeeze(1).tolist() == [True, True, True, True]
    assert td["next", "is_success"].squeeze(1).tolist() == [True, True, False, False]


@pytest.mark.parametrize(("use_goal", "double_dqn", "loss_function"),
                         [(True, False, "l2"), (True, True, "smooth_l1"), (False, False, "l2"), (False, True, "l2")])
def test_lean_forward_is_dqnloss_forward_bit_for_bit(use_goal: bool, double_dqn: bool, loss_function: str) -> None:
    """GDQNLoss.forward skips DQNLoss.forward's TensorDict plumbing; 30 Adam steps (3 hard target
    updates) through each give the same losses, td_error, weights and target weights, bit for bit."""
    from torchrl.objectives import DQNLoss

    torch.manual_seed(0)
    actor = make_qvalue_actor(SHAPE, N_ACTIONS, use_goal=use_goal)
    runs = []
    for reference in (False, True):
        loss = GDQNLoss(copy.deepcopy(actor), gamma=GAMMA, double_dqn=double_dqn, loss_function=loss_function)
        optim = torch.optim.Adam(loss.parameters(), lr=1e-2, foreach=True)
        updater = make_target_updater(loss, period=10)
        seen = []
        for step in range(30):
            data = batch(seed=step)
            out = DQNLoss.forward(loss, data) if reference else loss(data)
            optim.zero_grad()
            out["loss"].backward()
            optim.step()
            updater.step()
            seen.append((out["loss"].detach(), data["td_error"]))
        weights = list(loss.value_network_params.values(True, True))
        runs.append((seen, weights, list(loss.target_value_network_params.values(True, True))))
    (lean, w_lean, t_lean), (ref, w_ref, t_ref) = runs
    assert all(torch.equal(a, b) and torch.equal(c, d) for (a, c), (b, d) in zip(lean, ref, strict=True))
    assert all(torch.equal(a, b) for a, b in zip(w_lean + t_lean, w_ref + t_ref, strict=True))

