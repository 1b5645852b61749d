"""Recipe (ours, beyond the paper): which checkpoint of a run to test on unseen structures.

The unseen and arch recipes test each run's best-epoch policy, the paper's choice: the test epoch
with the highest SR. A test epoch is T = 1000 env steps over ``max(1, min(n_envs, T // (4 x
limit)))`` envs (``goalrl.agents.trainer.test_env_count``; the time limit is n_blocks x (H + W)
steps, so 4 envs of 250 steps at 3 blocks, 3 of about 333 at 4), and its SR counts the episodes
that end inside it (``goalrl.agents.epochs``). An episode that loops until the time limit counts
as a failure there, but it takes a whole time limit of its env's steps, where a built structure
takes a few: a looping policy finishes few episodes, so time-outs are a small share of the
epoch's episodes and the best epoch is picked by a metric that underweights the greedy policy's
commonest failure; its maximum over 100 noisy epochs reads higher than the policy builds. Here
every run of the arch recipe's cells (the same runs folder and configs:
``goalrl.experiments.unseen``; nothing is retrained when they have finished) is tested with both
its checkpoints, ``best`` and ``final`` (the last epoch), and one is picked per run by SR on a
validation draw of train structures (seed ``VALIDATION_SEED``; ties keep ``best``). Held-out
structures never take part in the choice. One extra column (ours, an evaluation aid) wraps the
picked policy in ``goalrl.agents.loop_guard.LoopGuard``, which breaks the greedy policy's cycles.

    python recipes/target_stacking_unseen_checkpoint.py --scale default --seeds 3 [--blocks 3,4]
        [--variants gdqn+pl,gdqn+pl+w256,gdqn+pl+cnn] [--reuse-only] [--split-by shape|grid]
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from goalrl.agents.evaluate import Evaluation, evaluate_checkpoint
from goalrl.agents.pick import VALIDATION_SEED  # train-split episodes that pick the checkpoint
from goalrl.core.results import Row
from goalrl.experiments.recipe_args import parse_recipe
from goalrl.experiments.runs import write_sweep
from goalrl.experiments.unseen import (
    ARCH_VARIANTS,
    EVAL_SEED,
    SCALES,
    arch_config_for,
    episodes_of,
    label_of,
    split_by_note,
    unseen_parser,
    unseen_sweep,
)

NAME = "target_stacking_unseen_checkpoint"
ARCH = "target_stacking_unseen_arch"  # the recipe whose cells (and runs) are tested here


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
    held = {w: ev("test", w, EVAL_SEED) for w in ("best", "final")}
    held["guarded"] = ev("test", picked, EVAL_SEED, guard=True)
    return RunTest(val, held, ev("train", picked, EVAL_SEED).success_rate, picked)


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
    p = unseen_parser(__doc__.splitlines()[0], ARCH_VARIANTS, seeds=None, what=f"variants of {ARCH}")
    args = parse_recipe(p, argv)
    episodes = episodes_of(args)
    # the runs of the unseen and arch recipes; --fingerprint trains its own tiny runs
    sweep, blocks, variants = unseen_sweep(args, ARCH_VARIANTS, NAME, arch_config_for)
    cells = [(n, v) for n in blocks for v in variants]
    rows = []
    for n, v in cells:
        if sweep.summaries[label_of(n, v)] is None:
            continue
        rows.append(cell_row(f"{n} blocks {v.upper()}",
                             [evaluate_run(run, episodes) for run in sweep.run_dirs(label_of(n, v))]))
        print(f"{label_of(n, v)}: held-out SR best {rows[-1].ours['held-out SR, best epoch']:.3f}, "
              f"final {rows[-1].ours['held-out SR, final']:.3f}, picked "
              f"{rows[-1].ours['held-out SR, picked']:.3f}")
    write_sweep(args, sweep, NAME, rows, title="Target stacking on unseen structures: best-epoch vs "
                "final checkpoint (ours): SR",
                config={"cells": [list(c) for c in cells], "episodes": episodes,
                        "eval_seed": EVAL_SEED, "validation_seed": VALIDATION_SEED,
                        "split_by": args.split_by},
                notes=_notes(args.scale, episodes, args.split_by))
    return 0


def _notes(scale: str, episodes: int, split_by: str) -> str:
    return (f"Scale {scale}: the runs of recipes/{ARCH}.py ({SCALES[scale][0]} training steps "
            f"each, GDQN+PL on the train structures; reused when finished). {split_by_note(split_by)} "
            "Each run has two "
            "checkpoints: 'best epoch' (the test epoch with the highest SR, the paper's choice) and "
            "'final' (the last epoch). 'picked': the one with the higher SR on "
            f"{episodes} validation episodes of train structures (seed {VALIDATION_SEED}; ties "
            "keep best epoch); held-out structures play no part in it. 'held-out SR' / 'train "
            f"SR': the first episode of each of {episodes} envs of that split (seed {EVAL_SEED}, "
            "as in the unseen and arch recipes), rolled greedily. 'held-out time-outs': the share "
            "of held-out episodes that hit the time limit (the greedy policy loops). A test epoch "
            "of the training run counts a time-out as a failure too, but it runs "
            "max(1, min(n_envs, T // (4 x limit))) envs (T = 1000 steps; 4 envs at 3 blocks, 3 "
            "at 4) and a looping episode uses a whole time limit of its env's steps, so time-outs "
            "are a small share of its episodes; here each env's first episode counts once, "
            "however it ends. '+ loop guard' (ours, an evaluation aid): the picked policy wrapped "
            "in goalrl.agents.loop_guard.LoopGuard, which never repeats an action from an "
            "observation it already took it from in the episode (a certain cycle in this "
            "deterministic env); every other column is the plain greedy policy. The paper has no "
            "such experiment.")


if __name__ == "__main__":
    sys.exit(main())
