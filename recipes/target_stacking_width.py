"""Recipe (ours, beyond the paper): the Q network's width at the paper's scale, GDQN+PL with the
paper's MLP of 2 x 64 hidden units beside 2 x 256 (+W256), mean ± std over seeds.

The paper-scale table (``recipes/target_stacking.py --scale paper``) leaves 4 blocks short of
0.95: its best variant, GDQN+PL, solves 8 of the 12 targets every time and fails mostly the four
with slabs side by side on the ground (flag-4-left / right, pyramid-4, wall-4). This recipe tests
whether the network is too small for that pool. Each run has the paper table's config (1M steps,
the stacking env's defaults, trained on grid, test epochs judged by pybullet) with only
``hidden`` changed, so the 2 x 64 rows retrain the paper table's GDQN+PL cells and must give its
numbers again (runs are deterministic). Beside them the policy SR (``--policy-episodes``, on by
default): each run's best and final checkpoints rolled greedily on 1000 fresh episodes, every one
to its end, a time-out a failure. Paper scale writes results/target_stacking_width.{json,md}.

    python recipes/target_stacking_width.py --scale paper --blocks 4 [--widths 64,256] [--workers 2]
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import replace

from goalrl.agents.config import TrainConfig
from goalrl.core.paper import MLP_WIDTH, STACKING_BLOCKS
from goalrl.experiments.parser import add_policy_flag, recipe_parser
from goalrl.experiments.recipe_args import parse_recipe
from goalrl.experiments.runs import (
    PolicySR,
    SeedSummary,
    ceiling_row,
    policy_sr,
    run_sweep,
    stacking_row,
    write_sweep,
)

NAME = "target_stacking_width"
STEPS = {"smoke": 1_000, "paper": 1_000_000}
JUDGE = "pybullet"  # the backend of the test epochs, as in the paper-scale table


def config_for(scale: str, blocks: int, hidden: int) -> TrainConfig:
    """GDQN+PL at the paper table's settings with a Q network of 2 x ``hidden`` units."""
    cfg = TrainConfig(env="stacking", blocks=blocks, agent="gdqn", reward="placement",
                      steps=STEPS[scale], backend="grid", judge=JUDGE, hidden=hidden)
    if scale == "smoke":
        return replace(cfg, epochs=5, test_steps=100, n_envs=8, frames_per_batch=32)
    return cfg


def label_of(hidden: int) -> str:
    """The row's variant: the paper's MLP, or ours with +W<hidden>."""
    return "GDQN+PL (2 x 64, the paper's MLP)" if hidden == MLP_WIDTH else f"GDQN+PL+W{hidden} (2 x {hidden})"


def agreement(summaries: Sequence[SeedSummary]) -> tuple[int, int]:
    """(runs whose final policy scored the same SR, OR and episodes under grid and the judge, runs)."""
    judged = [r["final_judged"] for s in summaries for r in s.runs if r.get("final_judged")]
    return sum(len({repr(v) for v in j.values()}) == 1 for j in judged), len(judged)


def main(argv: Sequence[str] | None = None) -> int:
    p = recipe_parser(__doc__.splitlines()[0], scales=tuple(STEPS))
    p.add_argument("--blocks", default="2,3,4", help="comma-separated block counts (2, 3, 4)")
    p.add_argument("--widths", default="64,256", help="comma-separated hidden widths of the Q network")
    add_policy_flag(p)
    args = parse_recipe(p, argv)
    blocks, widths = [int(b) for b in args.blocks.split(",")], [int(w) for w in args.widths.split(",")]
    if bad := [str(b) for b in blocks if b not in STACKING_BLOCKS] + [str(w) for w in widths if w < 1]:
        p.error(f"unknown block count or width: {', '.join(bad)}")
    sweep = run_sweep(args, {f"{n} blocks w{w}": config_for(args.scale, n, w)
                             for n in blocks for w in widths}, args.runs / f"{NAME}_{args.scale}")
    rows, cells, policy = [], {}, policy_sr(args, sweep)
    for n in blocks:
        rows.append(ceiling_row(n))
        for w in widths:
            if (s := sweep.summaries[f"{n} blocks w{w}"]) is None:
                continue
            rows.append(stacking_row(f"{n} blocks {label_of(w)}", s,  # ours: no paper number
                                     policy=policy.columns(f"{n} blocks w{w}")))
            cells[f"{n} w{w}"] = sweep.cell(f"{n} blocks w{w}")
            print(f"{n} blocks 2 x {w}: SR {s.success_rate:.3f} ± {s.success_rate_std:.3f}, "
                  f"last-10 {s.last_success_rate:.3f}")
    same, judged = agreement([s for s in sweep.summaries.values() if s is not None])
    write_sweep(args, sweep, NAME, rows,
                title="Target stacking, paper scale: Q-network width (ours), SR and OR",
                config={"blocks": blocks, "widths": widths, "steps": STEPS[args.scale], "judge": JUDGE},
                notes=_notes(args.scale, len(sweep.seeds), same, judged, policy),
                extra={"cells": cells, **policy.extra()})
    return 0


def _notes(scale: str, seeds: int, same: int, judged: int, policy: PolicySR) -> str:
    return (f"Scale {scale} ({STEPS[scale]} training steps per run), {seeds} seeds; GDQN+PL (ours: the "
            "placement reward) on the v1 pools, trained on grid, test epochs judged by "
            f"{JUDGE}; every setting but the Q network's hidden width is the "
            "paper-scale table's (recipes/target_stacking.py --scale paper), so its 2 x 64 rows "
            "retrain that table's GDQN+PL cells. SR/OR of the best test epoch (the paper's metric), "
            "final / last-10 SR of the same runs, mean ± std over seeds. The paper has no placement "
            "reward and no width study: every row is ours. "
            f"Final policies judged by grid and by the judge alike (SR, OR, episodes): {same} of "
            f"{judged} runs." + policy.note("the env's own time limit of n_blocks x (H + W) "
                                            "steps, on the grid backend the runs trained on, "
                                            "not the judge"))


if __name__ == "__main__":
    sys.exit(main())
