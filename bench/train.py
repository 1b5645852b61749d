"""Bench: training steps/s (env + learner) of GDQN on target stacking vs Stable-Baselines3 DQN.

Both at the paper's settings (MLP 2 x 64, replay memory 200K, epsilon 1.0 -> 0.1 over 20 % of the
steps) on the same env: ours through the batched TorchRL env + Collector, SB3 through the Gymnasium
id ``goalrl/TargetStacking-v1`` (pool v1, TrainConfig's default). Each pair runs at one update rate, the same gradient updates per
env step and batch size for both: the rate our tables use (16 batches of 128 every 256 env steps,
``EnvSpec.updates_per_batch`` of stacking) and SB3's default (one batch of 32 every 4 steps, that is
64 of 32 every 256). Both are timed from their config to a trained model: ours is one ``train``
call (env and network setup, 2 test epochs, checkpoints and the learning-curve figure included),
SB3's is ``gym.make`` + ``DQN(...)`` + ``learn``; 200K steps (the tables train 1M) so setup is a
small share of either. ``--envs`` adds rows of ours with more envs at the same update rate per
env step (the tables use 64). ``--old-learner`` adds rows of ours on the learner before issue 37
(``Learner.update`` per minibatch instead of ``goalrl.agents.lean``; the same weights).
``--nets`` picks the Q networks (the paper's MLP 2 x 64, default; the 2 x 256 of
target_stacking_width; the CNN of target_stacking_unseen_arch, in SB3 as a features extractor
with the same layers), ``--rates`` the update rates. Prints a table with our speed-up per pair;
writes bench/results/train.json (``--json``: another file).

    python bench/train.py --steps 200000 [--envs 64,256,1024] [--old-learner]
    python bench/train.py --steps 100000 --nets mlp256,cnn --rates tables --json bench/results/train_nets.json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any
from unittest import mock

# the tables' Q networks, as bench/learner.py times them (run as a script, bench/ is on the path)
from learner import NETS

from goalrl.agents.config import TrainConfig
from goalrl.agents.trainer import train
from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.core.threads import set_threads

OUT = Path("bench/results/train.json")
# (our updates, batch) per 256 env steps and the SB3 (train_freq, gradient_steps) of the same rate
RATES = {"tables": (16, 128, 256, 16), "sb3": (64, 32, 4, 1)}


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def bench_gdqn(steps: int, blocks: int, *, updates: int, batch: int, envs: int = 64,
               old_learner: bool = False, net: str = "mlp64") -> dict[str, float | str]:
    """Our trainer: 2 epochs, a tiny test epoch, so the time is training. ``envs`` envs, 4 steps
    each per collector batch, ``updates`` learner steps per 256 env steps (the same rate).
    ``old_learner``: ``Learner.update`` per minibatch (the lean steps never offered)."""
    arch, hidden = NETS[net]
    cfg = TrainConfig(env="stacking", blocks=blocks, steps=steps, epochs=2, test_steps=64,
                      buffer_size=200_000, updates_per_batch=updates * envs // 64, batch_size=batch,
                      n_envs=envs, frames_per_batch=4 * envs, logger="none", arch=arch, hidden=hidden)
    old = mock.patch("goalrl.agents.trainer.LeanSteps.of", return_value=None)
    with tempfile.TemporaryDirectory() as tmp, old if old_learner else contextlib.nullcontext():
        tic = time.perf_counter()
        results = train(cfg, tmp, progress=False)
        wall = time.perf_counter() - tic
    learner = ", old learner" if old_learner else ""
    return {"name": f"goalrl GDQN {net} ({envs} envs, {updates} x {batch} every 256 steps{learner})",
            "net": net, "steps": steps, "wall_s": wall, "steps_per_s": steps / wall,
            "peak_rss_mb": peak_rss_mb(), "learner": "old" if old_learner else "lean",
            "params_sha256": results["params_sha256"]}


def sb3_policy_kwargs(net: str, grid_shape: tuple[int, int]) -> dict[str, Any]:
    """SB3's ``policy_kwargs`` for our Q network ``net``: an MLP through ``net_arch`` (SB3's
    ``MultiInputPolicy`` concatenates every grid it is given), the CNN as a features extractor
    with our layers on (observation, desired_goal) as two channels, then one linear layer."""
    arch, hidden = NETS[net]
    if arch == "mlp":
        return {"net_arch": [hidden, hidden]}
    return {"features_extractor_class": _sb3_grid_cnn(),
            "features_extractor_kwargs": {"grid_shape": grid_shape, "hidden": hidden}, "net_arch": []}


def _sb3_grid_cnn() -> type:
    """``GoalQNet``'s CNN body without its last linear layer (two 3 x 3 convolutions of 32, a
    linear layer of ``hidden``, ReLUs) as an SB3 features extractor; SB3's Q head adds the last."""
    import torch
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    from goalrl.agents.networks import GoalQNet

    class GridCNN(BaseFeaturesExtractor):  # type: ignore[misc]
        def __init__(self, observation_space: Any, grid_shape: tuple[int, int], hidden: int) -> None:
            super().__init__(observation_space, features_dim=hidden)
            self.grid_shape = tuple(grid_shape)
            self.body = GoalQNet(self.grid_shape, 1, arch="cnn", hidden=hidden).body[:-1]

        def forward(self, obs: dict[str, Any]) -> Any:
            grids = torch.stack([obs["observation"], obs["desired_goal"]], dim=1)
            return self.body(grids.reshape(-1, 2, *self.grid_shape).float())

    return GridCNN


def bench_sb3(steps: int, blocks: int, *, train_freq: int, gradient_steps: int, batch: int,
              net: str = "mlp64") -> dict:
    """SB3 DQN with MultiInputPolicy (the Q network ``net``) on the Gymnasium id."""
    import gymnasium as gym
    from stable_baselines3 import DQN

    import goalrl.envs.gym  # noqa: F401  (registers the ids)

    tic = time.perf_counter()  # from construction, as ours is timed from its config
    env = gym.make("goalrl/TargetStacking-v1", n_blocks=blocks, flat=True, seed=0)  # pool v1, as ours
    kwargs = sb3_policy_kwargs(net, env.unwrapped.grid_shape)
    model = DQN("MultiInputPolicy", env, policy_kwargs=kwargs, buffer_size=200_000,
                learning_starts=steps // 100, exploration_fraction=0.2, exploration_final_eps=0.1,
                train_freq=train_freq, gradient_steps=gradient_steps, batch_size=batch,
                target_update_interval=1000, seed=0, device="cpu")
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - tic
    return {"name": f"SB3 DQN {net} (1 env, {gradient_steps} x {batch} every {train_freq} steps)",
            "net": net, "steps": steps, "wall_s": wall, "steps_per_s": steps / wall,
            "peak_rss_mb": peak_rss_mb()}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--blocks", type=int, default=2)
    p.add_argument("--envs", default="64", help="comma-separated env counts of ours (the tables: 64)")
    p.add_argument("--old-learner", action="store_true",
                   help="also rows of ours on the learner before issue 37 (Learner.update)")
    p.add_argument("--nets", default="mlp64",
                   help=f"comma-separated Q networks of {','.join(NETS)} (a pair of rows each)")
    p.add_argument("--rates", default=",".join(RATES),
                   help="comma-separated update rates: tables (16 x 128 per 256 steps), sb3 (SB3's "
                        "default, 1 x 32 every 4)")
    p.add_argument("--json", type=Path, default=OUT, help="the results file")
    args = p.parse_args()
    envs = [int(n) for n in args.envs.split(",")]
    if any(n < 4 or n % 4 for n in envs):  # 16 updates per 256 steps: envs / 4 per batch of 4 x envs
        p.error(f"--envs: each count must be a positive multiple of 4, got {args.envs}")
    nets, rates = args.nets.split(","), args.rates.split(",")
    if unknown := [n for n in nets if n not in NETS] + [r for r in rates if r not in RATES]:
        p.error(f"--nets / --rates: unknown {unknown}; expected some of {list(NETS)} / {list(RATES)}")
    set_threads(1)
    rows, pairs = [], []
    for net in nets:
        for rate in rates:
            r, q = pair_rows(args, envs, net, RATES[rate])
            rows += r
            pairs += q
    print(f"{'trainer':<68} {'steps/s':>9} {'wall s':>8} {'peak MB':>8}")
    for r in rows:
        print(f"{r['name']:<68} {r['steps_per_s']:>9.0f} {r['wall_s']:>8.1f} {r['peak_rss_mb']:>8.0f}")
    for pair in pairs:
        print(f"{pair['net']}, {pair['updates_per_256_steps']} x {pair['batch']} per 256 steps, "
              f"{pair['envs']} envs: goalrl ({pair['learner']} learner) / SB3 = {pair['speedup']:.1f}x")
    payload = {"bench": "train", "blocks": args.blocks, "steps": args.steps, "threads": 1,
               "rows": rows, "pairs": pairs, "provenance": provenance(cells=False),
               "note": "peak RSS is of the whole process, cumulative over rows; the tables train at "
                       "16 x 128 per 256 steps with 64 envs; more envs keep the update rate per env "
                       "step (updates per batch scaled with the batch)"}
    atomic_write_text(args.json, json.dumps(payload, indent=2))
    return 0


def pair_rows(args: argparse.Namespace, envs: list[int], net: str,
              rate: tuple[int, int, int, int]) -> tuple[list[dict], list[dict]]:
    """Ours (lean, and old with ``--old-learner``) at each env count and SB3 at one update rate
    ``(our updates, batch, SB3's train_freq, SB3's gradient_steps)``: the rows and the pairs."""
    updates, batch, sb3_freq, sb3_steps = rate
    def gdqn(n: int, old_learner: bool = False) -> dict:
        return bench_gdqn(args.steps, args.blocks, envs=n, updates=updates, batch=batch, net=net,
                          old_learner=old_learner)

    ours = [gdqn(n) for n in envs]
    old = [gdqn(n, old_learner=True) for n in envs] if args.old_learner else []
    for o, b in zip(ours, old, strict=False):  # the lean learner changes no bit
        assert o["params_sha256"] == b["params_sha256"], (o["name"], b["name"])
    sb3 = bench_sb3(args.steps, args.blocks, train_freq=sb3_freq, gradient_steps=sb3_steps,
                    batch=batch, net=net)
    pairs = [{"net": net, "updates_per_256_steps": updates, "batch": batch, "envs": n,
              "learner": o["learner"], "speedup": o["steps_per_s"] / sb3["steps_per_s"]}
             for n, o in [*zip(envs, ours, strict=True), *zip(envs, old, strict=False)]]
    return [*ours, *old, sb3], pairs


if __name__ == "__main__":
    sys.exit(main())
