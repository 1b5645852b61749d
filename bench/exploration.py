"""Benchmark: how often an exploring policy finishes a target at all (issue 35, item 5).

Sparse GDQN learns only from episodes that end in a finished target (the sparse reward is 1 then,
0 before). This rolls the uniform random policy, the exploration of epsilon-greedy at epsilon 1 and
of every fresh run, on the stacking env (the recipes' v1 pool, grid backend, the env's default
time limit ``n_blocks x (H + W)``, as the recipes) for each block count, ``--episodes`` envs each,
the first episode of each, and prints per block count the fraction of episodes per outcome
(success, wrong, collision, collapse, truncated).
A target that random play finishes once in N episodes gives sparse GDQN one rewarded episode per N
at the start of training, when epsilon is near 1. Writes bench/results/exploration.json.

    .venv/bin/python bench/exploration.py [--blocks 2,3,4] [--episodes 20000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from tensordict import TensorDictBase

from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.envs.registry import make_env
from goalrl.envs.rollouts import OUTCOMES, first_outcomes

OUT = Path("bench/results/exploration.json")


class RandomPolicy:
    """Uniform random actions (epsilon-greedy at epsilon 1), from its own seeded generator."""

    def __init__(self, n_actions: int, seed: int) -> None:
        self.n_actions = n_actions
        self.gen = torch.Generator().manual_seed(seed)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        n = td.batch_size[0]
        td.set("action", torch.randint(self.n_actions, (n,), generator=self.gen))
        return td


def measure(blocks: int, episodes: int, seed: int) -> dict[str, float]:
    """Fraction of ``episodes`` first episodes per outcome under the random policy."""
    env = make_env("stacking", batch_size=[episodes], seed=seed, n_blocks=blocks)
    try:
        n_actions = int(env.action_spec.space.n)
        outcomes = first_outcomes(RandomPolicy(n_actions, seed), env)
    finally:
        env.close()
    return {o: outcomes.count(o) / len(outcomes) for o in OUTCOMES}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--blocks", default="2,3,4")
    p.add_argument("--episodes", type=int, default=20_000)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    start = time.perf_counter()
    table = {}
    print(f"{'blocks':>6s} " + " ".join(f"{o:>10s}" for o in OUTCOMES))
    for blocks in (int(b) for b in a.blocks.split(",")):
        table[blocks] = row = measure(blocks, a.episodes, a.seed)
        print(f"{blocks:6d} " + " ".join(f"{row[o]:10.4f}" for o in OUTCOMES), flush=True)
    result = {"episodes": a.episodes, "seed": a.seed, "time_limit": "n_blocks x (H + W)",
              "policy": "uniform random (epsilon-greedy at epsilon 1)", "outcomes": table,
              "wall_time_s": round(time.perf_counter() - start, 1),
              "provenance": provenance(cells=False)}
    atomic_write_text(OUT, json.dumps(result, indent=2) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
