"""Recipe: DQN vs GDQN on goal-conditioned gridworld navigation (the paper's toy example table).

Paper (best test epoch, success = goal reached by a shortest path): 5x5 DQN 0.67 / GDQN 0.97,
7x7 DQN 0.67 / GDQN 0.95. Runs each (size, agent) cell over ``--seeds`` seeds and writes
results/gridworld_navigation.json + .md: best-epoch SR (the paper's metric), final-epoch SR and the
mean SR of the last 10 test epochs, each mean ± std over seeds, beside the paper's numbers.

    python recipes/gridworld_navigation.py --scale paper [--workers 2]  # 100K / 300K steps per run
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from goalrl.agents.config import TrainConfig
from goalrl.agents.trainer import run_title
from goalrl.core.results import Row, write_results
from goalrl.core.threads import set_threads
from goalrl.experiments.parser import recipe_parser
from goalrl.experiments.runs import fingerprint_cut, run_dir, run_grid

NAME = "gridworld_navigation"
PAPER = {(5, "dqn"): 0.67, (5, "gdqn"): 0.97, (7, "dqn"): 0.67, (7, "gdqn"): 0.95}


def config_for(scale: str, size: int, agent: str) -> TrainConfig:
    """The run config of one cell at a scale (paper: 100 epochs of 1000 / 3000 steps)."""
    base = TrainConfig(env="navigation", size=size, agent=agent)
    if scale == "smoke":
        return replace(base, steps=1_000, epochs=5, test_steps=40, n_envs=8, frames_per_batch=32)
    if scale == "default":
        return replace(base, steps=(20_000 if size == 5 else 60_000))
    return base


def test_episodes(root: Path, title: str, seeds: Sequence[int]) -> dict[str, float | None]:
    """Finished episodes per test epoch (mean over epochs and seeds) and in the best epoch (mean
    over seeds), from each run's history (``run_dir(root, title, seed)/results.json``)."""
    every, at_best = [], []
    for seed in seeds:
        run = json.loads((run_dir(root, title, seed) / "results.json").read_text())
        every += [h["episodes"] for h in run["history"]]
        at_best.append(run["history"][run["best_epoch"]]["episodes"])
    return {"episodes/epoch": statistics.fmean(every),
            "episodes at best": statistics.fmean(at_best)}


def main(argv: Sequence[str] | None = None) -> int:
    args = recipe_parser(__doc__.splitlines()[0]).parse_args(argv)
    set_threads(1)
    start, rows, cells, run_wall = time.perf_counter(), [], {}, 0.0
    seeds = list(range(args.seeds))
    configs = {key: config_for(args.scale, *key) for key in PAPER}
    if args.fingerprint:
        configs = {key: fingerprint_cut(cfg) for key, cfg in configs.items()}
    summaries = run_grid({run_title(cfg): cfg for cfg in configs.values()}, seeds,
                         Path(args.runs) / NAME, workers=args.workers, executor=args.executor,
                         progress=not args.no_progress, reuse_only=args.reuse_only,
                         fingerprint=args.fingerprint)
    missing: list[str] = []
    for (size, agent), paper in PAPER.items():
        cfg = configs[size, agent]
        s = summaries[run_title(cfg)]
        label = f"{size}x{size} {agent.upper()}"
        if s is None:
            missing.append(label)
            continue
        ours, spread = s.sr_metrics()  # best-epoch, final and last-10 SR, std over seeds
        ours.update(test_episodes(Path(args.runs) / NAME, run_title(cfg), seeds))
        rows.append(Row(label, ours, {"SR": paper}, spread))
        run_wall += s.wall_time_s
        cells[label] = {"config": cfg.resolved().to_dict(), "runs": s.runs}
        print(f"{label}: SR {s.success_rate:.3f} ± {s.success_rate_std:.3f} (paper {paper})")
    notes = (f"Scale {args.scale}, {len(seeds)} seeds; the per-epoch SR of every run is in the JSON "
             "(extra.cells). Wall time: sum over the runs (shared 2-core machine). Success = goal "
             "reached by a shortest path, in ours and in the paper. A test epoch is the paper's 100 "
             "greedy steps in one env, episodes ending only at the goal, and SR counts the finished "
             "episodes: 'episodes/epoch' is their mean number per test epoch, 'episodes at best' "
             "the number in the best epoch. Where a policy rarely reaches the goal (DQN, which "
             "sees no goal) the best of 100 epochs is an epoch with one or two lucky episodes, so "
             "its best-epoch SR says little: read the final and last-10 columns.")
    if missing:
        notes += f" Not run yet (no finished runs for all seeds): {', '.join(missing)}."
    write_results(NAME, rows, title="Gridworld navigation: DQN vs GDQN", out_dir=args.results,
                  config={"scale": args.scale, "seeds": seeds,
                                                **({"fingerprint": True} if args.fingerprint else {})}, wall_time_s=max(time.perf_counter() - start, run_wall),
                  notes=notes, extra={"cells": cells})
    return 0


if __name__ == "__main__":
    sys.exit(main())
