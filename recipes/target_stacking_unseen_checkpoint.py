"""Recipe (ours, beyond the paper): which checkpoint of a run to test on unseen structures.

The unseen and arch recipes test each run's best-epoch policy, the paper's choice: the test epoch
with the highest SR. A test epoch is T = 1000 env steps over 64 envs (about 15 steps each), and
its SR counts only the episodes that end inside it (``goalrl.agents.epochs``). An episode that
loops until the time limit (n_blocks x (H + W) steps) never ends inside one, so the best epoch is
picked by a metric that cannot see the greedy policy's commonest failure, and its maximum over
100 noisy epochs reads higher than the policy builds. Here every run of the arch recipe's cells
(the same runs folder and configs; nothing is retrained when they have finished) is tested with
both its checkpoints, ``best`` and ``final`` (the last epoch), and one is picked per run by SR on
a validation draw of train structures (seed ``VALIDATION_SEED``; ties keep ``best``). Held-out
structures never take part in the choice. One extra column (ours, an evaluation aid) wraps the
picked policy in ``goalrl.agents.loop_guard.LoopGuard``, which breaks the greedy policy's cycles.

    python recipes/target_stacking_unseen_checkpoint.py --scale default --seeds 3 [--blocks 3,4]
        [--variants gdqn+pl,gdqn+pl+w256,gdqn+pl+cnn] [--reuse-only]
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # recipes are scripts, not a package

import target_stacking_unseen_arch as arch  # noqa: E402

from goalrl.core.results import Row, write_results  # noqa: E402
from goalrl.core.threads import set_threads  # noqa: E402
from goalrl.experiments.evaluate import FINGERPRINT_EPISODES, Evaluation, evaluate_checkpoint  # noqa: E402
from goalrl.experiments.parser import recipe_parser  # noqa: E402
from goalrl.experiments.runs import fingerprint_cut, fingerprint_runs, run_dir, run_grid  # noqa: E402

NAME = "target_stacking_unseen_checkpoint"
unseen = arch.unseen
VALIDATION_SEED = 20_000  # train-split episodes that pick the checkpoint (EVAL_SEED's are reported)


@dataclass
class RunTest:
    """One run's checkpoints on the validation draw, the held-out split and the train split."""

    validation: dict[str, float]
    """SR of each checkpoint on the validation episodes (train structures)"""
    held_out: dict[str, Evaluation]
    """per checkpoint, and "guarded": the picked one wrapped in LoopGuard"""
    train_sr: float
    picked: str


def evaluate_run(run: Path, episodes: int) -> RunTest:
    """Pick ``run``'s checkpoint on validation train episodes, then test both on held-out ones."""
    def ev(split: str, which: str, seed: int, guard: bool = False) -> Evaluation:
        return evaluate_checkpoint(run, which=which, episodes=episodes, seed=seed, split=split,
                                   guard=guard)

    val = {w: ev("train", w, VALIDATION_SEED).success_rate for w in ("best", "final")}
    picked = "final" if val["final"] > val["best"] else "best"
    held = {w: ev("test", w, unseen.EVAL_SEED) for w in ("best", "final")}
    held["guarded"] = ev("test", picked, unseen.EVAL_SEED, guard=True)
    return RunTest(val, held, ev("train", picked, unseen.EVAL_SEED).success_rate, picked)


def cell_row(label: str, tests: list[RunTest]) -> Row:
    """Held-out SR of each checkpoint and of the picked one (mean ± std over seeds)."""
    import numpy as np

    per = {"held-out SR, best epoch": [t.held_out["best"].success_rate for t in tests],
           "held-out SR, final": [t.held_out["final"].success_rate for t in tests],
           "held-out SR, picked": [t.held_out[t.picked].success_rate for t in tests],
           "held-out SR, picked + loop guard": [t.held_out["guarded"].success_rate for t in tests],
           "train SR, picked": [t.train_sr for t in tests],
           "held-out time-outs, picked": [t.held_out[t.picked].counts()["truncated"]
                                          / len(t.held_out[t.picked].outcomes) for t in tests]}
    ours = {k: float(np.mean(v)) for k, v in per.items()}
    ours["seeds picking final (share)"] = sum(t.picked == "final" for t in tests) / len(tests)
    spread = {k: float(np.std(v)) for k, v in per.items()} if len(tests) > 1 else {}
    return Row(label, ours, {}, spread)


def main(argv: Sequence[str] | None = None) -> int:
    p = recipe_parser(__doc__.splitlines()[0], scales=tuple(unseen.SCALES))
    p.add_argument("--blocks", default="3,4", help="comma-separated block counts (2, 3, 4)")
    p.add_argument("--variants", default=",".join(arch.VARIANTS),
                   help=f"comma-separated variants of {arch.NAME}")
    args = p.parse_args(argv)
    set_threads(1)
    cells = [(int(n), v) for n in args.blocks.split(",") for v in args.variants.split(",")]
    unknown = sorted({v for _, v in cells} - set(arch.VARIANTS)) + [str(n) for n, _ in cells
                                                                   if n not in (2, 3, 4)]
    if unknown:
        p.error(f"unknown variant or block count: {', '.join(dict.fromkeys(unknown))}")
    start, episodes, seeds = time.perf_counter(), unseen.SCALES[args.scale][1], list(range(args.seeds))
    episodes = FINGERPRINT_EPISODES if args.fingerprint else episodes
    root = Path(args.runs) / f"{unseen.NAME}_{args.scale}"  # the runs of the unseen and arch recipes
    configs = {f"{n} blocks {v}": arch.config_for(args.scale, v, n) for n, v in cells}
    if args.fingerprint:  # trains its own tiny runs, --reuse-only or not
        configs = {label: fingerprint_cut(cfg) for label, cfg in configs.items()}
    summaries = run_grid(configs, seeds, root, workers=args.workers, executor=args.executor,
                         progress=not args.no_progress, reuse_only=args.reuse_only,
                         fingerprint=args.fingerprint)
    rows, missing = [], []
    for n, v in cells:
        label = f"{n} blocks {v}"
        if summaries[label] is None:
            missing.append(label)
            continue
        rows.append(cell_row(f"{n} blocks {v.upper()}",
                             [evaluate_run(run_dir(root, label, k), episodes) for k in seeds]))
        print(f"{label}: held-out SR best {rows[-1].ours['held-out SR, best epoch']:.3f}, final "
              f"{rows[-1].ours['held-out SR, final']:.3f}, picked {rows[-1].ours['held-out SR, picked']:.3f}")
    write_results(NAME, rows, title="Target stacking on unseen structures: best-epoch vs final "
                  "checkpoint (ours): SR",
                  config={"scale": args.scale, "seeds": seeds, "cells": [list(c) for c in cells],
                          "episodes": episodes, "eval_seed": unseen.EVAL_SEED,
                          "validation_seed": VALIDATION_SEED,
                          **({"fingerprint": True} if args.fingerprint else {})},
                  wall_time_s=time.perf_counter() - start, notes=_notes(args.scale, missing),
                  out_dir=args.results, extra=fingerprint_runs(summaries) if args.fingerprint else None)
    return 0


def _notes(scale: str, missing: list[str]) -> str:
    steps, episodes = unseen.SCALES[scale]
    text = (f"Scale {scale}: the runs of recipes/{arch.NAME}.py ({steps} training steps each, "
            "GDQN+PL on the train structures; reused when finished, so the wall time is mostly "
            "the tests). Each run has two checkpoints: 'best epoch' (the test epoch with the "
            "highest SR, the paper's choice) and 'final' (the last epoch). 'picked': the one with "
            f"the higher SR on {episodes} validation episodes of train structures (seed "
            f"{VALIDATION_SEED}; ties keep best epoch); held-out structures play no part in it. "
            f"'held-out SR' / 'train SR': the first episode of each of {episodes} envs of that "
            f"split (seed {unseen.EVAL_SEED}, as in the unseen and arch recipes), rolled greedily. "
            "'held-out time-outs': the share of held-out episodes that hit the time limit (the "
            "greedy policy loops), which a test epoch of the training run cannot count. '+ loop "
            "guard' (ours, an evaluation aid): the picked policy wrapped in "
            "goalrl.agents.loop_guard.LoopGuard, which never repeats an action from an "
            "observation it already took it from in the episode (a certain cycle in this "
            "deterministic env); every other column is the plain greedy policy. The paper has no "
            "such experiment.")
    return text + (f" Not run yet: {', '.join(missing)}." if missing else "")


if __name__ == "__main__":
    sys.exit(main())
