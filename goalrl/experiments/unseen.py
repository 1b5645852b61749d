"""The cells the unseen-structures recipes share (``recipes/target_stacking_unseen*.py``).

Every policy trains on the train split of the seeded random structures of
``goalrl.envs.random_targets`` (env ``stacking-unseen``) and is rolled greedily on the first
episode of K envs of the held-out split (``split_sr``, seed ``EVAL_SEED``) and of its own train
split; ``--split-by`` picks what the split hashes (``SPLIT_BY``: "shape", the env's v1 and the
default, or "grid", v0, which the committed results files were made with). ``VARIANTS`` are the unseen recipe's cells (``config_for``), ``ARCH_VARIANTS`` the arch
recipe's (``arch_config_for``: an unseen cell with another Q network, so its MLP cells are the
unseen recipe's and reuse their runs); the three recipes keep their runs in one folder
(``runs_root``), so the checkpoint recipe tests the runs the other two trained.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable, Collection
from pathlib import Path

import numpy as np

from goalrl.agents.config import TrainConfig
from goalrl.agents.evaluate import FINGERPRINT_EPISODES
from goalrl.agents.policy import load_policy
from goalrl.core.results import Row
from goalrl.envs import make_env
from goalrl.envs.random_targets import (
    DEFAULT_SPLIT_BY,
    HELD_OUT_SHARE,
    SPLIT_BY,
    goal_free_bound,
    random_pool,
)
from goalrl.envs.rollouts import first_outcomes
from goalrl.experiments.parser import recipe_parser
from goalrl.experiments.recipe_args import RecipeArgs
from goalrl.experiments.runs import SeedSummary, Sweep, Variant, parse_cells, run_sweep, variants

RUNS_FOLDER = "target_stacking_unseen"  # runs/<RUNS_FOLDER>_<scale>: the three recipes' runs
VARIANTS = variants(
    Variant("gdqn", "placement"), Variant("gdqn", "placement", times=3),
    Variant("gdqn", "placement", hidden=256), Variant("gdqn", "placement", times=3, hidden=256),
    Variant("gdqn", "distance"), Variant("gdqn", "distance", her=True), Variant("dqn", "placement"))
# arch recipe variant -> (the unseen variant it starts from, Q network arch)
ARCH_VARIANTS = {"gdqn+pl": ("gdqn+pl", "mlp"), "gdqn+pl+w256": ("gdqn+pl+w256", "mlp"),
                 "gdqn+pl+cnn": ("gdqn+pl", "cnn")}
# scale -> (training steps per run, greedy episodes per split)
SCALES = {"smoke": (1_000, 8), "default": (1_000_000, 300)}
EVAL_SEED = 10_000  # episodes of the split evaluation (not a training seed)


def config_for(scale: str, variant: str, blocks: int,
               split_by: str = DEFAULT_SPLIT_BY) -> TrainConfig:
    """One cell: the variant trained on the train structures of ``blocks`` blocks, split by
    ``split_by``."""
    v = VARIANTS[variant]
    cfg = TrainConfig(env="stacking-unseen", blocks=blocks, agent=v.agent, reward=v.reward,
                      her=v.her, steps=v.times * SCALES[scale][0], hidden=v.hidden,
                      extra={"split": "train", "split_by": split_by})
    if scale == "smoke":
        return dataclasses.replace(cfg, epochs=5, test_steps=100, n_envs=8, frames_per_batch=32)
    return cfg


def arch_config_for(scale: str, variant: str, blocks: int,
                    split_by: str = DEFAULT_SPLIT_BY) -> TrainConfig:
    """The arch recipe's cell: the unseen cell it starts from with its Q network (equal configs
    reuse the unseen recipe's runs)."""
    base, arch = ARCH_VARIANTS[variant]
    return dataclasses.replace(config_for(scale, base, blocks, split_by), arch=arch)


def unseen_parser(description: str, known: Collection[str], *, seeds: int | None = 1,
                  what: str = "variants") -> argparse.ArgumentParser:
    """The recipe parser of the three recipes: their scales, ``--blocks`` (default 3,4),
    ``--variants`` (default ``known``, all of them) and ``--split-by`` (default shape);
    ``--seeds`` defaults to ``seeds`` (None: the kit's)."""
    p = recipe_parser(description, scales=tuple(SCALES))
    p.add_argument("--blocks", default="3,4", help="comma-separated block counts (2, 3, 4)")
    p.add_argument("--variants", default=",".join(known), help=f"comma-separated {what}")
    p.add_argument("--split-by", choices=tuple(SPLIT_BY), default=DEFAULT_SPLIT_BY,
                   help="what the train / held-out split hashes: shape (up to shift and mirror, "
                        "env v1) or grid (the absolute grid, v0: the committed results files)")
    if seeds is not None:
        p.set_defaults(seeds=seeds)
    return p


def label_of(blocks: int, variant: str) -> str:
    """A cell's label in the sweep (its runs folder: ``<runs>/<label>/seed<S>``)."""
    return f"{blocks} blocks {variant}"


def unseen_sweep(args: RecipeArgs, known: Collection[str], recipe: str,
                 config: Callable[[str, str, int, str], TrainConfig]
                 ) -> tuple[Sweep, list[int], list[str]]:
    """Every cell of ``--blocks`` x ``--variants`` (of ``known``) as ``config(scale, variant,
    blocks, split_by)``, swept in the shared runs folder; the sweep, the block counts and the
    variants."""
    blocks, names = parse_cells(args, known, recipe)
    configs = {label_of(n, v): config(args.scale, v, n, args.split_by) for n in blocks for v in names}
    return run_sweep(args, configs, runs_root(args)), blocks, names


def split_rows(sweep: Sweep, blocks: list[int], names: list[str], episodes: int,
               split_by: str = DEFAULT_SPLIT_BY) -> list[Row]:
    """Per block count its goal-free bound, then the held-out / train SR row of every finished
    cell (``variant_row``), on the splits by ``split_by``."""
    rows = []
    for n in blocks:
        rows.append(bound_row(n, split_by))
        for v in names:
            if (s := sweep.summaries[label_of(n, v)]) is None:
                continue
            rows.append(variant_row(f"{n} blocks {v.upper()}", s, sweep.run_dirs(label_of(n, v)),
                                    n, episodes, split_by))
            print(f"{label_of(n, v)}: held-out SR {rows[-1].ours['held-out SR']:.3f}, train SR "
                  f"{rows[-1].ours['train SR']:.3f}")
    return rows


def runs_root(args: RecipeArgs) -> Path:
    """The runs folder of the three recipes at ``args.scale``."""
    return Path(args.runs) / f"{RUNS_FOLDER}_{args.scale}"


def episodes_of(args: RecipeArgs) -> int:
    """Greedy episodes per split: the scale's, or the fingerprint's few under ``--fingerprint``."""
    return FINGERPRINT_EPISODES if args.fingerprint else SCALES[args.scale][1]


def split_sr(run: Path, blocks: int, split: str, episodes: int,
             split_by: str = DEFAULT_SPLIT_BY) -> float:
    """SR of the run's best policy over the first episode of ``episodes`` envs of ``split`` (of
    the split by ``split_by``)."""
    env = make_env("stacking-unseen", n_blocks=blocks, batch_size=[episodes], seed=EVAL_SEED,
                   extra={"split": split, "split_by": split_by})
    outcomes = first_outcomes(load_policy(run), env)
    env.close()
    return sum(o == "success" for o in outcomes) / len(outcomes)


def variant_row(label: str, s: SeedSummary, runs: list[Path], blocks: int, episodes: int,
                split_by: str = DEFAULT_SPLIT_BY) -> Row:
    """Held-out and train SR (mean ± std over seeds) beside the training run's metrics."""
    held = [split_sr(r, blocks, "test", episodes, split_by) for r in runs]
    train = [split_sr(r, blocks, "train", episodes, split_by) for r in runs]
    ours = {"held-out SR": float(np.mean(held)), "train SR": float(np.mean(train)),
            "training run SR": s.success_rate, "training run last-10 SR": s.last_success_rate}
    spread = ({"held-out SR": float(np.std(held)), "train SR": float(np.std(train)),
               "training run SR": s.success_rate_std} if len(runs) > 1 else {})
    return Row(label, ours, {}, spread)


def bound_row(blocks: int, split_by: str = DEFAULT_SPLIT_BY) -> Row:
    """The goal-free bound on both splits (at most one structure per orientation sequence)."""
    return Row(f"{blocks} blocks goal-free bound",
               {"held-out SR": goal_free_bound(random_pool(blocks, "test", split_by=split_by)),
                "train SR": goal_free_bound(random_pool(blocks, "train", split_by=split_by))})


def split_note(episodes: int) -> str:
    """The notes' sentence on the 'held-out SR' / 'train SR' columns."""
    return (f"'held-out SR' / 'train SR': the run's best-epoch policy rolled greedily, the first "
            f"episode of each of {episodes} envs of that split (seed {EVAL_SEED})")


def split_by_note(split_by: str) -> str:
    """The notes' sentence on what the train / held-out split hashes (``--split-by``)."""
    what = {"shape": "each structure's shape up to a sideways shift and a mirror (env v1), so no "
                     "held-out shape is a training shape",
            "grid": "each structure's absolute grid (env v0), so a held-out structure can be a "
                    "training one shifted or mirrored"}[split_by]
    return (f"Train / held-out split (--split-by {split_by}): about {HELD_OUT_SHARE:.0%} of the "
            f"structures held out by a hash of {what} (goalrl.envs.random_targets).")
