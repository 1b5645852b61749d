"""Recipe: target stacking with DQN, GDQN, GDQN+OR, GDQN+DT (the paper's table) plus GDQN+HER,
GDQN+DT+HER, GDQN+PL and DQN+PL (ours; PL: the placement reward), for 2 / 3 / 4 blocks; SR and OR
of the best test epoch (the paper's metric) beside the final-epoch SR and the mean SR of the
last 10 test epochs, mean ± std over seeds, and the policy SR (``--policy-episodes``, on by
default): each run's best and final checkpoints rolled greedily on 1000 fresh episodes, every one
to its end, a time-out a failure (``goalrl.experiments.runs.policy_sr``).

Paper SR: DQN 0.70/0.43/0.00, GDQN 0.72/0.67/0.17, GDQN+OR 0.77/0.63/0.55, GDQN+DT 0.78/0.65/0.56;
OR: DQN 0.70/0.43/0.03, GDQN 0.82/0.76/0.41, GDQN+OR 0.84/0.86/0.73, GDQN+DT 0.88/0.83/0.79.
Training runs on the grid backend; ``--judge`` names the backend of the test epochs (default: pybullet
at paper scale, the paper's engine family; grid otherwise); with a judge other than grid the table
adds, per block count, the final policies' SR judged by grid and by the judge on the same test
episodes, and it always adds the goal-free ceiling of the pool (``goalrl.envs.ceiling``).
Finished runs are reused (same config -> same result), so a sweep can be resumed or extended with
``--blocks`` / ``--variants``; the table holds every cell that has all its seeds. Paper scale
writes results/target_stacking_paper.{json,md}, the other scales results/target_stacking.{json,md}.

    python recipes/target_stacking.py --scale paper --blocks 2 --variants gdqn+dt+her [--workers 2]
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import replace

from goalrl.agents.config import TrainConfig
from goalrl.backends import available_backends
from goalrl.core.paper import STACKING_OR, STACKING_SR, stacking_value
from goalrl.core.results import Row
from goalrl.experiments.parser import add_policy_flag, recipe_parser
from goalrl.experiments.recipe_args import parse_recipe
from goalrl.experiments.runs import (
    Columns,
    SeedSummary,
    Variant,
    ceiling_row,
    parse_cells,
    policy_sr,
    run_sweep,
    stacking_row,
    variants,
    write_sweep,
)

NAME = "target_stacking"
VARIANTS = variants(
    Variant("dqn"), Variant("gdqn"), Variant("gdqn", "overlap"), Variant("gdqn", "distance"),
    Variant("gdqn", her=True), Variant("gdqn", "distance", her=True), Variant("gdqn", "placement"),
    Variant("dqn", "placement"))
STEPS = {"smoke": 1_000, "default": 200_000, "paper": 1_000_000}
TRAIN_BACKEND = "grid"  # training stays on the analytic backend (fast); --judge tests
# how the policy SR's episodes end (goalrl.agents.evaluate: the env the run trained on)
POLICY_LIMIT = (f"the env's own time limit of n_blocks x (H + W) steps, on the {TRAIN_BACKEND} "
                "backend the runs trained on, not the judge")


def default_judge(scale: str) -> str:
    """The backend that judges the test epochs: pybullet at paper scale, grid otherwise."""
    return "pybullet" if scale == "paper" else TRAIN_BACKEND


def config_for(scale: str, variant: str, blocks: int, judge: str = TRAIN_BACKEND) -> TrainConfig:
    """Run config of one cell (paper: 100 epochs of 10 000 steps, test epochs of 1000)."""
    v = VARIANTS[variant]
    cfg = TrainConfig(env="stacking", blocks=blocks, agent=v.agent, reward=v.reward, her=v.her,
                      steps=STEPS[scale], backend=TRAIN_BACKEND,
                      judge=None if judge == TRAIN_BACKEND else judge)
    if scale == "smoke":
        return replace(cfg, epochs=5, test_steps=100, n_envs=8, frames_per_batch=32)
    return cfg


def judged_rows(blocks: int, summaries: list[SeedSummary], judge: str) -> list[Row]:
    """The final policies of every cell of ``blocks`` tested on the same episodes under the
    training backend and under the judge: mean final SR over cells and seeds, one row each."""
    runs = [r["final_judged"] for s in summaries for r in s.runs if r.get("final_judged")]
    if judge == TRAIN_BACKEND or not runs:
        return []
    return [Row(f"{blocks} blocks, final policies judged by {b}",
                {"final SR": sum(j[b]["success_rate"] for j in runs) / len(runs)})
            for b in (TRAIN_BACKEND, judge)]


def variant_row(blocks: int, variant: str, s: SeedSummary, policy: Columns | None = None) -> Row:
    """A cell's SR columns, its ``policy`` SR columns and OR (mean ± std over seeds) beside the
    paper's SR and OR."""
    return stacking_row(f"{blocks} blocks {variant.upper()}", s,
                        {"SR": stacking_value(STACKING_SR, variant, blocks),
                         "OR": stacking_value(STACKING_OR, variant, blocks)}, policy)


def main(argv: Sequence[str] | None = None) -> int:
    p = recipe_parser(__doc__.splitlines()[0])
    p.add_argument("--blocks", default="2,3,4", help="comma-separated block counts")
    p.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated variants")
    p.add_argument("--judge", choices=available_backends(), default=None,
                   help="backend of the test epochs (default: pybullet at paper scale, else grid)")
    add_policy_flag(p)
    args = parse_recipe(p, argv)
    judge = args.judge or default_judge(args.scale)
    blocks, names = parse_cells(args, VARIANTS, NAME)
    rows, cells = [], {}
    sweep = run_sweep(args, {f"{n} blocks {v}": config_for(args.scale, v, n, judge)
                             for n in blocks for v in names}, args.runs / f"{NAME}_{args.scale}")
    policy = policy_sr(args, sweep)
    for n in blocks:
        rows.append(ceiling_row(n))
        done = [s for v in names if (s := sweep.summaries[f"{n} blocks {v}"]) is not None]
        for v in names:
            if (s := sweep.summaries[f"{n} blocks {v}"]) is None:
                continue
            rows.append(variant_row(n, v, s, policy.columns(f"{n} blocks {v}")))
            cells[f"{n} {v}"] = sweep.cell(f"{n} blocks {v}")
            print(f"{n} blocks {v}: SR {s.success_rate:.3f} ± {s.success_rate_std:.3f} "
                  f"(final {s.final_success_rate:.3f}), OR {s.overlap_ratio:.3f}")
        rows += judged_rows(n, done, judge)
    notes = (f"Scale {args.scale} ({STEPS[args.scale]} training steps per run), {len(sweep.seeds)} "
             f"seeds; trained on the {TRAIN_BACKEND} backend, test epochs judged by {judge}; pools v1. "
             "Goal-free ceiling: the best SR of any policy that does not see the target "
             "(exhaustive over the pool; goalrl.envs.ceiling). "
             "SR/OR of the best test epoch (as the paper), final / last-10 SR of the same runs, "
             "mean ± std over seeds; the per-epoch SR / OR of every run is in the JSON "
             "(extra.cells). "
             "Rows in upper case without a paper number are ours, not the paper's. "
             "HER: TorchRL HERReplayBuffer, 'future' goals from next/achieved_goal. "
             "PL (ours): the placement reward, sparse + 1 for a block that comes to rest wholly inside "
             "the target, - 1 for one with a cell outside."
             + policy.note(POLICY_LIMIT))
    name = f"{NAME}_paper" if args.scale == "paper" else NAME  # both tables kept side by side
    write_sweep(args, sweep, name, rows,
                title=f"Target stacking ({args.scale} scale): success rate (SR) and overlap ratio (OR)",
                config={"blocks": blocks, "variants": names, "judge": judge},
                notes=notes, extra={"cells": cells, **policy.extra()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
