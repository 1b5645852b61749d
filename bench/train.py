"""Bench: training steps/s (env + learner) of GDQN on target stacking vs Stable-Baselines3 DQN.

Both at the paper's settings (MLP 2 x 64, replay memory 200K, epsilon 1.0 -> 0.1 over 20 % of the
steps) on the same env: ours through the batched TorchRL env + Collector, SB3 through the Gymnasium
id ``goalrl/TargetStacking-v0``. SB3 runs twice: its default update rate (one batch of 32 every 4
steps) and ours (4 batches of 128 every 256 steps). Prints a table; writes bench/results/train.json.

    python bench/train.py --steps 50000
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

from goalrl.agents.config import TrainConfig
from goalrl.agents.trainer import train
from goalrl.core.io import atomic_write_text
from goalrl.core.threads import set_threads

OUT = Path("bench/results/train.json")


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def bench_gdqn(steps: int, blocks: int) -> dict[str, float | str]:
    """Our trainer: 2 epochs, a tiny test epoch, so the time is training."""
    cfg = TrainConfig(env="stacking", blocks=blocks, steps=steps, epochs=2, test_steps=64,
                      buffer_size=200_000)
    with tempfile.TemporaryDirectory() as tmp:
        tic = time.perf_counter()
        train(cfg, tmp, progress=False)
        wall = time.perf_counter() - tic
    return {"name": "goalrl GDQN (64 envs, Collector)", "steps": steps, "wall_s": wall,
            "steps_per_s": steps / wall, "peak_rss_mb": peak_rss_mb()}


def bench_sb3(steps: int, blocks: int, *, train_freq: int, gradient_steps: int, batch: int) -> dict:
    """SB3 DQN with MultiInputPolicy (2 x 64) on the Gymnasium id."""
    import gymnasium as gym
    from stable_baselines3 import DQN

    import goalrl.envs.gym  # noqa: F401  (registers the ids)

    env = gym.make("goalrl/TargetStacking-v0", n_blocks=blocks, flat=True, seed=0)
    model = DQN("MultiInputPolicy", env, policy_kwargs={"net_arch": [64, 64]}, buffer_size=200_000,
                learning_starts=steps // 100, exploration_fraction=0.2, exploration_final_eps=0.1,
                train_freq=train_freq, gradient_steps=gradient_steps, batch_size=batch,
                target_update_interval=1000, seed=0, device="cpu")
    tic = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - tic
    return {"name": f"SB3 DQN (1 env, {gradient_steps} x {batch} every {train_freq} steps)",
            "steps": steps, "wall_s": wall, "steps_per_s": steps / wall, "peak_rss_mb": peak_rss_mb()}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=50_000)
    p.add_argument("--blocks", type=int, default=2)
    args = p.parse_args()
    set_threads(1)
    rows = [
        bench_gdqn(args.steps, args.blocks),
        bench_sb3(args.steps, args.blocks, train_freq=4, gradient_steps=1, batch=32),
        bench_sb3(args.steps, args.blocks, train_freq=256, gradient_steps=4, batch=128),
    ]
    print(f"{'trainer':<48} {'steps/s':>9} {'wall s':>8} {'peak MB':>8}")
    for r in rows:
        print(f"{r['name']:<48} {r['steps_per_s']:>9.0f} {r['wall_s']:>8.1f} {r['peak_rss_mb']:>8.0f}")
    payload = {"bench": "train", "blocks": args.blocks, "steps": args.steps, "threads": 1,
               "rows": rows, "note": "peak RSS is of the whole process, cumulative over rows"}
    atomic_write_text(OUT, json.dumps(payload, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
