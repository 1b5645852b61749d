"""Recipe: target stacking with DQN, GDQN, GDQN+OR, GDQN+DT (the paper's table) plus GDQN+HER,
GDQN+DT+HER, GDQN+PL and DQN+PL (ours; PL: the placement reward), for 2 / 3 / 4 blocks; SR and OR
of the best test epoch (the paper's metric) beside the final-epoch SR and the mean SR of the
last 10 test epochs, mean ± std over seeds.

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
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from goalrl.agents.config import TrainConfig
from goalrl.backends import available_backends
from goalrl.core.results import Row, write_results
from goalrl.core.threads import set_threads
from goalrl.experiments.parser import recipe_parser
from goalrl.experiments.runs import SeedSummary, fingerprint_cut, run_grid

NAME = "target_stacking"
# variant -> (agent, reward, her)
VARIANTS = {
    "dqn": ("dqn", "sparse", False),
    "gdqn": ("gdqn", "sparse", False),
    "gdqn+or": ("gdqn", "overlap", False),
    "gdqn+dt": ("gdqn", "distance", False),
    "gdqn+her": ("gdqn", "sparse", True),
    "gdqn+dt+her": ("gdqn", "distance", True),
    "gdqn+pl": ("gdqn", "placement", False),
    "dqn+pl": ("dqn", "placement", False),
}
PAPER_SR = {"dqn": (0.70, 0.43, 0.00), "gdqn": (0.72, 0.67, 0.17),
            "gdqn+or": (0.77, 0.63, 0.55), "gdqn+dt": (0.78, 0.65, 0.56)}
PAPER_OR = {"dqn": (0.70, 0.43, 0.03), "gdqn": (0.82, 0.76, 0.41),
            "gdqn+or": (0.84, 0.86, 0.73), "gdqn+dt": (0.88, 0.83, 0.79)}
BLOCKS = (2, 3, 4)
STEPS = {"smoke": 1_000, "default": 200_000, "paper": 1_000_000}
TRAIN_BACKEND = "grid"  # training stays on the analytic backend (fast); --judge tests


def default_judge(scale: str) -> str:
    """The backend that judges the test epochs: pybullet at paper scale, grid otherwise."""
    return "pybullet" if scale == "paper" else TRAIN_BACKEND


def config_for(scale: str, variant: str, blocks: int, judge: str = TRAIN_BACKEND) -> TrainConfig:
    """Run config of one cell (paper: 100 epochs of 10 000 steps, test epochs of 1000)."""
    agent, reward, her = VARIANTS[variant]
    cfg = TrainConfig(env="stacking", blocks=blocks, agent=agent, reward=reward, her=her,
                      steps=STEPS[scale], backend=TRAIN_BACKEND,
                      judge=None if judge == TRAIN_BACKEND else judge)
    if scale == "smoke":
        return replace(cfg, epochs=5, test_steps=100, n_envs=8, frames_per_batch=32)
    return cfg


def paper_value(table: dict[str, tuple[float, ...]], variant: str, blocks: int) -> float | None:
    return table[variant][BLOCKS.index(blocks)] if variant in table else None


def ceiling_row(blocks: int) -> Row:
    """The best SR any goal-free policy can reach on the pool (exhaustive, goalrl.envs.ceiling)."""
    from goalrl.envs.ceiling import goal_free_ceiling
    from goalrl.envs.targets import target_pool

    return Row(f"{blocks} blocks goal-free ceiling", {"SR": goal_free_ceiling(target_pool(blocks))})


def judged_rows(blocks: int, summaries: list[SeedSummary], judge: str) -> list[Row]:
    """The final policies of every cell of ``blocks`` tested on the same episodes under the
    training backend and under the judge: mean final SR over cells and seeds, one row each."""
    runs = [r["final_judged"] for s in summaries for r in s.runs if r.get("final_judged")]
    if judge == TRAIN_BACKEND or not runs:
        return []
    return [Row(f"{blocks} blocks, final policies judged by {b}",
                {"final SR": sum(j[b]["success_rate"] for j in runs) / len(runs)})
            for b in (TRAIN_BACKEND, judge)]


def main(argv: Sequence[str] | None = None) -> int:
    p = recipe_parser(__doc__.splitlines()[0])
    p.add_argument("--blocks", default="2,3,4", help="comma-separated block counts")
    p.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated variants")
    p.add_argument("--judge", choices=available_backends(), default=None,
                   help="backend of the test epochs (default: pybullet at paper scale, else grid)")
    args = p.parse_args(argv)
    judge = args.judge or default_judge(args.scale)
    set_threads(1)
    blocks = [int(b) for b in args.blocks.split(",")]
    variants = args.variants.split(",")
    unknown = sorted(set(variants) - set(VARIANTS)) + sorted({str(b) for b in blocks} - {"2", "3", "4"})
    if unknown:
        raise SystemExit(f"unknown variant or block count: {', '.join(unknown)}")
    start, rows, cells, run_wall = time.perf_counter(), [], {}, 0.0
    missing: list[str] = []
    seeds = list(range(args.seeds))
    configs = {f"{n} blocks {v}": config_for(args.scale, v, n, judge) for n in blocks for v in variants}
    if args.fingerprint:
        configs = {label: fingerprint_cut(cfg) for label, cfg in configs.items()}
    summaries = run_grid(configs, seeds, Path(args.runs) / f"{NAME}_{args.scale}",
                         workers=args.workers, executor=args.executor, progress=not args.no_progress,
                         reuse_only=args.reuse_only, fingerprint=args.fingerprint)
    for n in blocks:
        rows.append(ceiling_row(n))
        done = [s for v in variants if (s := summaries[f"{n} blocks {v}"]) is not None]
        for variant in variants:
            cfg, s = configs[f"{n} blocks {variant}"], summaries[f"{n} blocks {variant}"]
            if s is None:
                missing.append(f"{n} blocks {variant}")
                continue
            sr, sr_spread = s.sr_metrics()
            spread = {**sr_spread, "OR": s.overlap_ratio_std or 0.0} if len(seeds) > 1 else sr_spread
            rows.append(Row(f"{n} blocks {variant.upper()}", {**sr, "OR": s.overlap_ratio},
                            {"SR": paper_value(PAPER_SR, variant, n), "OR": paper_value(PAPER_OR, variant, n)},
                            spread))
            run_wall += s.wall_time_s
            cells[f"{n} {variant}"] = {"config": cfg.resolved().to_dict(), "runs": s.runs}
            print(f"{n} blocks {variant}: SR {s.success_rate:.3f} ± {s.success_rate_std:.3f} "
                  f"(final {s.final_success_rate:.3f}), OR {s.overlap_ratio:.3f}")
        rows += judged_rows(n, done, judge)
    notes = (f"Scale {args.scale} ({STEPS[args.scale]} training steps per run), {len(seeds)} seeds; "
             f"trained on the {TRAIN_BACKEND} backend, test epochs judged by {judge}; pools v1. "
             "Goal-free ceiling: the best SR of any policy that does not see the target "
             "(exhaustive over the pool; goalrl.envs.ceiling). "
             "SR/OR of the best test epoch (as the paper), final / last-10 SR of the same runs, "
             "mean ± std over seeds; the per-epoch SR / OR of every run is in the JSON "
             "(extra.cells). Wall time: sum over the runs (shared 2-core machine). "
             "Rows in upper case without a paper number are ours, not the paper's. "
             "HER: TorchRL HERReplayBuffer, 'future' goals from next/achieved_goal. "
             "PL (ours): the placement reward, sparse + 1 for a block that comes to rest wholly inside "
             "the target, - 1 for one with a cell outside.")
    if missing:
        notes += f" Not run yet (no finished runs for all seeds): {', '.join(missing)}."
    name = f"{NAME}_paper" if args.scale == "paper" else NAME  # both tables kept side by side
    write_results(name, rows, title=f"Target stacking ({args.scale} scale): success rate (SR) and overlap ratio (OR)",
                  out_dir=args.results, config={"scale": args.scale, "seeds": seeds, "blocks": blocks,
                                                "variants": variants, "judge": judge,
                                                **({"fingerprint": True} if args.fingerprint else {})},
                  wall_time_s=max(time.perf_counter() - start, run_wall), notes=notes, extra={"cells": cells})
    return 0


if __name__ == "__main__":
    sys.exit(main())
