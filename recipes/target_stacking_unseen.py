"""Recipe (ours, beyond the paper): target stacking on structures never seen in training.

The paper trains and tests on one small pool. Here every policy trains on the train split of the
seeded random structures of ``goalrl.envs.random_targets`` (env ``stacking-unseen``, hundreds of
standing, buildable structures, ``left`` anywhere) and is then rolled greedily on K episodes of
the held-out split, whose structures (split by a hash of their grid) no policy ever saw, and on K
episodes of its own train split for comparison. Variants: GDQN+PL (goal-parameterized, our
placement reward), GDQN+DT (the paper's best shaping), GDQN+DT+HER (hindsight goals: every
structure the agent happens to build becomes a goal) and DQN+PL (goal-free: it cannot know which
structure is asked, so it is bounded by the goal-free bound row); GDQN+PL+3X trains 3 times as
many steps; +W256 widens the Q network's two hidden layers from 64 to 256 units. The training
run's own best-epoch SR (the paper's metric, on train structures) is shown beside.

    python recipes/target_stacking_unseen.py --scale default [--blocks 3,4] [--variants gdqn+pl,dqn+pl]
        [--seeds 1] [--workers 2]
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from goalrl.agents.config import TrainConfig
from goalrl.agents.policy import load_policy
from goalrl.core.results import Row, write_results
from goalrl.core.threads import set_threads
from goalrl.envs import make_env
from goalrl.envs.random_targets import HELD_OUT_SHARE, goal_free_bound, random_pool
from goalrl.experiments.evaluate import FINGERPRINT_EPISODES
from goalrl.experiments.parser import recipe_parser
from goalrl.experiments.runs import (
    SeedSummary,
    fingerprint_cut,
    fingerprint_runs,
    run_dir,
    run_grid,
)
from goalrl.robot.episode import first_outcomes

NAME = "target_stacking_unseen"
# variant -> (agent, reward, HER, training steps as a multiple of the scale's, Q-net hidden width)
VARIANTS = {"gdqn+pl": ("gdqn", "placement", False, 1, 64),
            "gdqn+pl+3x": ("gdqn", "placement", False, 3, 64),
            "gdqn+pl+w256": ("gdqn", "placement", False, 1, 256),
            "gdqn+pl+w256+3x": ("gdqn", "placement", False, 3, 256),
            "gdqn+dt": ("gdqn", "distance", False, 1, 64),
            "gdqn+dt+her": ("gdqn", "distance", True, 1, 64),
            "dqn+pl": ("dqn", "placement", False, 1, 64)}
# scale -> (training steps per run, greedy episodes per split)
SCALES = {"smoke": (1_000, 8), "default": (1_000_000, 300)}
EVAL_SEED = 10_000  # episodes of the split evaluation (not a training seed)


def config_for(scale: str, variant: str, blocks: int) -> TrainConfig:
    """One cell: the variant trained on the train structures of ``blocks`` blocks."""
    agent, reward, her, times, hidden = VARIANTS[variant]
    cfg = TrainConfig(env="stacking-unseen", blocks=blocks, agent=agent, reward=reward, her=her,
                      steps=times * SCALES[scale][0], hidden=hidden, extra={"split": "train"})
    if scale == "smoke":
        return replace(cfg, epochs=5, test_steps=100, n_envs=8, frames_per_batch=32)
    return cfg


def split_sr(run: Path, blocks: int, split: str, episodes: int) -> float:
    """SR of the run's best policy over the first episode of ``episodes`` envs of ``split``."""
    env = make_env("stacking-unseen", n_blocks=blocks, batch_size=[episodes], seed=EVAL_SEED,
                   extra={"split": split})
    outcomes = first_outcomes(load_policy(run), env)
    env.close()
    return sum(o == "success" for o in outcomes) / len(outcomes)


def variant_row(label: str, s: SeedSummary, runs: list[Path], blocks: int, episodes: int) -> Row:
    """Held-out and train SR (mean ± std over seeds) beside the training run's metrics."""
    import numpy as np

    held = [split_sr(r, blocks, "test", episodes) for r in runs]
    train = [split_sr(r, blocks, "train", episodes) for r in runs]
    ours = {"held-out SR": float(np.mean(held)), "train SR": float(np.mean(train)),
            "training run SR": s.success_rate, "training run last-10 SR": s.last_success_rate}
    spread = ({"held-out SR": float(np.std(held)), "train SR": float(np.std(train)),
               "training run SR": s.success_rate_std} if len(runs) > 1 else {})
    return Row(label, ours, {}, spread)


def bound_row(blocks: int) -> Row:
    """The goal-free bound on both splits (at most one structure per orientation sequence)."""
    return Row(f"{blocks} blocks goal-free bound",
               {"held-out SR": goal_free_bound(random_pool(blocks, "test")),
                "train SR": goal_free_bound(random_pool(blocks, "train"))})


def main(argv: Sequence[str] | None = None) -> int:
    p = recipe_parser(__doc__.splitlines()[0], scales=tuple(SCALES))
    p.add_argument("--blocks", default="3,4", help="comma-separated block counts (2, 3, 4)")
    p.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated variants")
    p.set_defaults(seeds=1)
    args = p.parse_args(argv)
    set_threads(1)
    blocks, variants = [int(b) for b in args.blocks.split(",")], args.variants.split(",")
    if bad := sorted(set(variants) - set(VARIANTS)) + [str(b) for b in blocks if b not in (2, 3, 4)]:
        p.error(f"unknown variant or block count: {', '.join(bad)}")
    start = time.perf_counter()
    episodes = FINGERPRINT_EPISODES if args.fingerprint else SCALES[args.scale][1]
    seeds = list(range(args.seeds))
    root = Path(args.runs) / f"{NAME}_{args.scale}"
    configs = {f"{n} blocks {v}": config_for(args.scale, v, n) for n in blocks for v in variants}
    if args.fingerprint:
        configs = {label: fingerprint_cut(cfg) for label, cfg in configs.items()}
    summaries = run_grid(configs, seeds, root, workers=args.workers, executor=args.executor,
                         progress=not args.no_progress, reuse_only=args.reuse_only,
                         fingerprint=args.fingerprint)
    rows, missing, sizes = [], [], {}
    for n in blocks:
        rows.append(bound_row(n))
        sizes[n] = {split: len(random_pool(n, split)) for split in ("train", "test")}
        for v in variants:
            label = f"{n} blocks {v}"
            if (s := summaries[label]) is None:
                missing.append(label)
                continue
            row = variant_row(f"{n} blocks {v.upper()}", s, [run_dir(root, label, k) for k in seeds],
                              n, episodes)
            rows.append(row)
            print(f"{label}: held-out SR {row.ours['held-out SR']:.3f}, train SR "
                  f"{row.ours['train SR']:.3f}")
    write_results(NAME, rows, title="Target stacking on structures never seen in training (ours): SR",
                  config={"scale": args.scale, "seeds": seeds, "blocks": blocks, "variants": variants,
                          "steps": SCALES[args.scale][0], "episodes": episodes, "pool_sizes": sizes,
                          **({"fingerprint": True} if args.fingerprint else {})},
                  wall_time_s=time.perf_counter() - start, notes=_notes(args.scale, sizes, missing),
                  out_dir=args.results, extra=fingerprint_runs(summaries) if args.fingerprint else None)
    return 0


def _notes(scale: str, sizes: dict, missing: list[str]) -> str:
    steps, episodes = SCALES[scale]
    pools = "; ".join(f"{n} blocks: {s['train']} train / {s['test']} held-out structures"
                      for n, s in sizes.items())
    text = (f"Scale {scale}: {steps} training steps per run ({3 * steps} for +3X) on the train "
            "structures (grid backend, "
            "the stacking env's defaults: 64 envs, 16 updates per batch, vanilla DQN target, an "
            "MLP of 2 x 64 hidden units, 2 x 256 for +W256); "
            f"{pools} (about {HELD_OUT_SHARE:.0%} held out by a hash of each structure's grid, "
            "goalrl.envs.random_targets). 'held-out SR' / 'train SR': the run's best-epoch policy "
            f"rolled greedily, the first episode of each of {episodes} envs of that split (seed "
            f"{EVAL_SEED}); 'training run SR' / 'last-10 SR': the run's own test epochs on train "
            "structures (best epoch, the paper's metric; mean of the last 10). Goal-free bound: at "
            "most one structure per orientation sequence can be built by a policy that does not "
            "see the goal (an upper bound; the exhaustive ceiling of goalrl.envs.ceiling does not "
            "scale to these pools). The paper has no such experiment.")
    return text + (f" Not run yet: {', '.join(missing)}." if missing else "")


if __name__ == "__main__":
    sys.exit(main())
