"""Bench: where a GDQN training step's time goes (cProfile over ``goalrl.agents.trainer.train``).

Runs the trainer at the tables' settings (target stacking, MLP 2 x 64, 64 envs, 16 batches of 128
every 256 env steps, one thread) under cProfile and splits the wall time of ``train`` into the
parts that a speed-up would have to shrink: the learner (``goalrl.agents.lean``: replay draw, target
forward, the MLP's loss and backward by hand, gradient clip + Adam, target sync), replay extend, the collector (env step,
policy) and the rest (test epochs, checkpoints, the learning-curve figure, imports). A learner
call is k updates (``ms/call`` of its parts is per update); ``bench/learner.py`` times an update
without cProfile. Parts are cumulative times of named
functions, so a part's children are inside it; cProfile's own overhead inflates the many small
calls, so read the shares, not the absolute times. Prints a table; writes
bench/results/profile_train.json.

    python bench/profile_train.py --steps 30000
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import tempfile
import time
from pathlib import Path

from goalrl.agents.config import TrainConfig
from goalrl.agents.trainer import train
from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.core.threads import set_threads

OUT = Path("bench/results/profile_train.json")
# part -> (file suffix, function name), with the depth its label is printed at
PARTS: tuple[tuple[str, str, str, int], ...] = (
    ("train (total)", "goalrl/agents/trainer.py", "train", 0),
    ("learner (Learner.learn: k updates a call)", "goalrl/agents/trainer.py", "learn", 1),
    ("replay draw (LeanSteps._draw)", "goalrl/agents/lean.py", "_draw", 2),
    ("target forward (LeanSteps._next_q)", "goalrl/agents/lean.py", "_next_q", 2),
    ("loss + backward by hand (MLP: LeanSteps._loss_and_grads)", "goalrl/agents/lean.py",
     "_loss_and_grads", 2),
    ("loss forward (autograd path: LeanSteps._loss)", "goalrl/agents/lean.py", "_loss", 2),
    ("backward (autograd path)", "goalrl/agents/lean.py", "_backward", 2),
    ("gradient clip + Adam (_FlatAdam.step)", "goalrl/agents/lean.py", "step", 2),
    ("target sync", "goalrl/agents/lean.py", "_target_step", 2),
    ("replay extend", "replay_buffers/replay_buffers/tensordict.py", "extend", 1),
    ("collector", "torchrl/collectors/_single.py", "rollout", 1),
    ("env step (TargetStackingEnv._step)", "goalrl/envs/stacking.py", "_step", 2),
    ("test epochs", "goalrl/agents/epochs.py", "run_test_epoch", 1),
    ("learning-curve figure", "goalrl/core/figures.py", "plot_learning_curve", 1),
)


def cumulative(stats: pstats.Stats, suffix: str, name: str) -> tuple[float, int]:
    """Cumulative seconds and primitive calls of the function ``name`` in a file ending ``suffix``
    (of the outermost, where several share the name: a wrapper and the method it calls)."""
    table = stats.stats  # type: ignore[attr-defined]
    found = [(cum, prim) for (file, _, func), (prim, _, _, cum, _) in table.items()
             if func == name and file.replace("\\", "/").endswith(suffix)]
    return max(found, default=(0.0, 0))


def profile(steps: int, blocks: int) -> tuple[pstats.Stats, float]:
    cfg = TrainConfig(env="stacking", blocks=blocks, steps=steps, epochs=2, test_steps=64,
                      buffer_size=200_000, logger="none")
    prof = cProfile.Profile()
    with tempfile.TemporaryDirectory() as tmp:
        tic = time.perf_counter()
        prof.runcall(train, cfg, tmp, progress=False)
        wall = time.perf_counter() - tic
    return pstats.Stats(prof), wall


def _row(part: str, depth: int, seconds: float, calls: int, total: float) -> dict:
    return {"part": part, "depth": depth, "seconds": seconds, "calls": calls,
            "share": seconds / total if total else 0.0,
            "ms_per_call": 1e3 * seconds / calls if calls else 0.0}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=30_000)
    p.add_argument("--blocks", type=int, default=2)
    args = p.parse_args()
    if args.steps < 1_000:
        p.error(f"--steps {args.steps}: at least 1000, or no update runs")
    set_threads(1)
    stats, wall = profile(args.steps, args.blocks)
    total = cumulative(stats, "goalrl/agents/trainer.py", "train")[0]
    rows = [_row(label, depth, *cumulative(stats, suffix, name), total)
            for label, suffix, name, depth in PARTS]
    rest = total - sum(r["seconds"] for r in rows if r["depth"] == 1)
    rows.append(_row("other (env and net setup, checkpoints, imports)", 1, rest, 0, total))
    print(f"{'part':<50} {'s':>7} {'share':>7} {'calls':>7} {'ms/call':>8}")
    for r in rows:
        label = "  " * r["depth"] + r["part"]
        print(f"{label:<50} {r['seconds']:>7.2f} {r['share']:>7.1%} {r['calls']:>7} {r['ms_per_call']:>8.3f}")
    print(f"{args.steps} steps in {wall:.1f} s under cProfile ({args.steps / wall:.0f} steps/s)")
    payload = {"bench": "profile_train", "blocks": args.blocks, "steps": args.steps, "threads": 1,
               "wall_s": wall, "rows": rows, "provenance": provenance(cells=False),
               "note": "cumulative times under cProfile (children inside parents); shares of train()"}
    atomic_write_text(OUT, json.dumps(payload, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
