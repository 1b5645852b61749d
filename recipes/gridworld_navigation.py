"""Recipe: DQN vs GDQN on goal-conditioned gridworld navigation (the paper's toy example table).

Paper (best test epoch, success = goal reached by a shortest path): 5x5 DQN 0.67 / GDQN 0.97,
7x7 DQN 0.67 / GDQN 0.95. Runs each (size, agent) cell over ``--seeds`` seeds and writes
results/gridworld_navigation.json + .md: best-epoch SR (the paper's metric), final-epoch SR and the
mean SR of the last 10 test epochs, each mean ± std over seeds, beside the paper's numbers; and
the policy SR (``--policy-episodes``, on by default): the best and the final checkpoint of each run
rolled greedily on 1000 fresh episodes, every one run to its end under a time limit of 4 x (H + W)
steps (``goalrl.agents.evaluate.navigation_time_limit``), a time-out a failure.

    python recipes/gridworld_navigation.py --scale paper [--workers 2]  # 100K / 300K steps per run
"""

from __future__ import annotations

import json
import statistics
import sys
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from goalrl.agents.config import TrainConfig
from goalrl.agents.evaluate import navigation_time_limit
from goalrl.agents.trainer import run_title
from goalrl.core.paper import GRIDWORLD
from goalrl.core.results import Row
from goalrl.experiments.parser import add_policy_flag, recipe_parser
from goalrl.experiments.recipe_args import parse_recipe
from goalrl.experiments.runs import Sweep, policy_sr, run_sweep, write_sweep

NAME = "gridworld_navigation"


def config_for(scale: str, size: int, agent: str) -> TrainConfig:
    """The run config of one cell at a scale (paper: 100 epochs of 1000 / 3000 steps)."""
    base = TrainConfig(env="navigation", size=size, agent=agent)
    if scale == "smoke":
        return replace(base, steps=1_000, epochs=5, test_steps=40, n_envs=8, frames_per_batch=32)
    if scale == "default":
        return replace(base, steps=(20_000 if size == 5 else 60_000))
    return base


def run_results(sweep: Sweep, title: str) -> list[dict[str, Any]]:
    """Each seed's ``results.json`` of the cell ``title`` (in ``sweep.run_dirs(title)``)."""
    return [json.loads((run_folder / "results.json").read_text()) for run_folder in sweep.run_dirs(title)]


def test_episodes(sweep: Sweep, title: str) -> dict[str, float | None]:
    """Finished episodes per test epoch (mean over epochs and seeds) and in the best epoch (mean
    over seeds), from each run's history."""
    every, at_best = [], []
    for run in run_results(sweep, title):
        every += [h["episodes"] for h in run["history"]]
        at_best.append(run["history"][run["best_epoch"]]["episodes"])
    return {"episodes/epoch": statistics.fmean(every),
            "episodes at best": statistics.fmean(at_best)}


def best_epoch_note(sweep: Sweep, labels: dict[str, str]) -> str:
    """The notes' sentence on the best epochs of the runs (``labels``: row label -> cell title):
    how many hold a single finished episode, and which runs' best epoch is epoch 0."""
    single, first, total = 0, [], 0
    for label, title in labels.items():
        for seed, run in zip(sweep.seeds, run_results(sweep, title), strict=True):
            total += 1
            single += run["history"][run["best_epoch"]]["episodes"] == 1
            first += [f"{label} seed {seed}"] if run["best_epoch"] == 0 else []
    return (f" Under the paper's rules (the highest SR, ties to the earliest epoch) the best epoch "
            f"holds a single finished episode in {single} of {total} runs, and it is epoch 0, the "
            f"first test after one epoch of training, for {', '.join(first) or 'no run'}: the "
            "policy SR (best ckpt) column rolls that checkpoint.") if total else ""


def policy_limit() -> str:
    """How the policy SR's episodes end, for its note."""
    sizes = sorted({size for size, _ in GRIDWORLD})
    steps = ", ".join(f"{navigation_time_limit(n)} at {n}x{n}" for n in sizes)
    return (f"a time limit of 4 x (H + W) steps, {steps}, which cuts no shortest path: "
            "goalrl.agents.evaluate.navigation_time_limit; success, as in the paper, only by a "
            "shortest path")


def main(argv: Sequence[str] | None = None) -> int:
    p = recipe_parser(__doc__.splitlines()[0])
    add_policy_flag(p)
    args = parse_recipe(p, argv)
    rows, cells = [], {}
    titles = {key: run_title(config_for(args.scale, *key)) for key in GRIDWORLD}
    sweep = run_sweep(args, {titles[key]: config_for(args.scale, *key) for key in GRIDWORLD},
                      args.runs / NAME)
    policy, done = policy_sr(args, sweep), {}
    for (size, agent), paper in GRIDWORLD.items():
        s, label = sweep.summaries[titles[size, agent]], f"{size}x{size} {agent.upper()}"
        if s is None:
            continue
        ours, spread = s.sr_metrics()  # best-epoch, final and last-10 SR, std over seeds
        more, more_spread = policy.columns(titles[size, agent])
        ours = {**ours, **more, **test_episodes(sweep, titles[size, agent])}
        rows.append(Row(label, ours, {"SR": paper}, {**spread, **more_spread}))
        cells[label], done[label] = sweep.cell(titles[size, agent]), titles[size, agent]
        print(f"{label}: SR {s.success_rate:.3f} ± {s.success_rate_std:.3f} (paper {paper})"
              + "".join(f", {k} {v:.3f}" for k, v in more.items() if v is not None))
    notes = (f"Scale {args.scale}, {len(sweep.seeds)} seeds; the per-epoch SR of every run is in "
             "the JSON (extra.cells). Success = goal "
             "reached by a shortest path, in ours and in the paper. A test epoch is the paper's 100 "
             "greedy steps in one env, episodes ending only at the goal, and SR counts the finished "
             "episodes: 'episodes/epoch' is their mean number per test epoch, 'episodes at best' "
             "the number in the best epoch. Where a policy rarely reaches the goal (DQN, which "
             "sees no goal) the best of 100 epochs is an epoch with one or two lucky episodes, so "
             "its best-epoch SR says little: read the final and last-10 columns."
             + best_epoch_note(sweep, done) + policy.note(policy_limit()))
    write_sweep(args, sweep, NAME, rows, title="Gridworld navigation: DQN vs GDQN", notes=notes,
                extra={"cells": cells, **policy.extra()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
