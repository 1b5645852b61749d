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
(``Learner.update`` per minibatch instead of ``goalrl.agents.lean``; the same weights). Prints a
table with our speed-up per pair; writes bench/results/train.json.

    python bench/train.py --steps 200000 [--envs 64,256,1024] [--old-learner]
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
from unittest import mock

from goalrl.agents.config import TrainConfig
from goalrl.agents.trainer import train
from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.core.threads import set_threads

OUT = Path("bench/results/train.json")
# (our updates, batch) per 256 env steps and the SB3 (train_freq, gradient_steps) of the same rate
RATES = ((16, 128, 256, 16), (64, 32, 4, 1))


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def bench_gdqn(steps: int, blocks: int, *, updates: int, batch: int, envs: int = 64,
               old_learner: bool = False) -> dict[str, float | str]:
    """Our trainer: 2 epochs, a tiny test epoch, so the time is training. ``envs`` envs, 4 steps
    each per collector batch, ``updates`` learner steps per 256 env steps (the same rate).
    ``old_learner``: ``Learner.update`` per minibatch (the lean steps never offered)."""
    cfg = TrainConfig(env="stacking", blocks=blocks, steps=steps, epochs=2, test_steps=64,
                      buffer_size=200_000, updates_per_batch=updates * envs // 64, batch_size=batch,
                      n_envs=envs, frames_per_batch=4 * envs, logger="none")
    old = mock.patch("goalrl.agents.trainer.LeanSteps.of", return_value=None)
    with tempfile.TemporaryDirectory() as tmp, old if old_learner else contextlib.nullcontext():
        tic = time.perf_counter()
        results = train(cfg, tmp, progress=False)
        wall = time.perf_counter() - tic
    learner = ", old learner" if old_learner else ""
    return {"name": f"goalrl GDQN ({envs} envs, {updates} x {batch} every 256 steps{learner})",
            "steps": steps, "wall_s": wall, "steps_per_s": steps / wall, "peak_rss_mb": peak_rss_mb(),
            "learner": "old" if old_learner else "lean", "params_sha256": results["params_sha256"]}


def bench_sb3(steps: int, blocks: int, *, train_freq: int, gradient_steps: int, batch: int) -> dict:
    """SB3 DQN with MultiInputPolicy (2 x 64) on the Gymnasium id."""
    import gymnasium as gym
    from stable_baselines3 import DQN

    import goalrl.envs.gym  # noqa: F401  (registers the ids)

    tic = time.perf_counter()  # from construction, as ours is timed from its config
    env = gym.make("goalrl/TargetStacking-v1", n_blocks=blocks, flat=True, seed=0)  # pool v1, as ours
    model = DQN("MultiInputPolicy", env, policy_kwargs={"net_arch": [64, 64]}, buffer_size=200_000,
                learning_starts=steps // 100, exploration_fraction=0.2, exploration_final_eps=0.1,
                train_freq=train_freq, gradient_steps=gradient_steps, batch_size=batch,
                target_update_interval=1000, seed=0, device="cpu")
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - tic
    return {"name": f"SB3 DQN (1 env, {gradient_steps} x {batch} every {train_freq} steps)",
            "steps": steps, "wall_s": wall, "steps_per_s": steps / wall, "peak_rss_mb": peak_rss_mb()}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--blocks", type=int, default=2)
    p.add_argument("--envs", default="64", help="comma-separated env counts of ours (the tables: 64)")
    p.add_argument("--old-learner", action="store_true",
                   help="also rows of ours on the learner before issue 37 (Learner.update)")
    args = p.parse_args()
    envs = [int(n) for n in args.envs.split(",")]
    if any(n < 4 or n % 4 for n in envs):  # 16 updates per 256 steps: envs / 4 per batch of 4 x envs
        p.error(f"--envs: each count must be a positive multiple of 4, got {args.envs}")
    set_threads(1)
    rows, pairs = [], []
    for updates, batch, sb3_freq, sb3_steps in RATES:  # (ours per 256 steps, SB3's train_freq)
        ours = [bench_gdqn(args.steps, args.blocks, updates=updates, batch=batch, envs=n) for n in envs]
        old = [bench_gdqn(args.steps, args.blocks, updates=updates, batch=batch, envs=n, old_learner=True)
               for n in envs] if args.old_learner else []
        for o, b in zip(ours, old, strict=False):  # the lean learner changes no bit
            assert o["params_sha256"] == b["params_sha256"], (o["name"], b["name"])
        sb3 = bench_sb3(args.steps, args.blocks, train_freq=sb3_freq, gradient_steps=sb3_steps, batch=batch)
        rows += [*ours, *old, sb3]
        pairs += [{"updates_per_256_steps": updates, "batch": batch, "envs": n, "learner": o["learner"],
                   "speedup": o["steps_per_s"] / sb3["steps_per_s"]}
                  for n, o in [*zip(envs, ours, strict=True), *zip(envs, old, strict=False)]]
    print(f"{'trainer':<62} {'steps/s':>9} {'wall s':>8} {'peak MB':>8}")
    for r in rows:
        print(f"{r['name']:<62} {r['steps_per_s']:>9.0f} {r['wall_s']:>8.1f} {r['peak_rss_mb']:>8.0f}")
    for pair in pairs:
        print(f"{pair['updates_per_256_steps']} x {pair['batch']} per 256 steps, {pair['envs']} envs: "
              f"goalrl ({pair['learner']} learner) / SB3 = {pair['speedup']:.1f}x")
    payload = {"bench": "train", "blocks": args.blocks, "steps": args.steps, "threads": 1,
               "rows": rows, "pairs": pairs, "provenance": provenance(cells=False),
               "note": "peak RSS is of the whole process, cumulative over rows; the tables train at "
                       "16 x 128 per 256 steps with 64 envs; more envs keep the update rate per env "
                       "step (updates per batch scaled with the batch)"}
    atomic_write_text(OUT, json.dumps(payload, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
