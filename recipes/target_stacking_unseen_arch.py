"""Recipe (ours, beyond the paper): which Q network builds structures never seen in training.

``recipes/target_stacking_unseen.py`` trains the paper's Q network, an MLP over the flattened state
and goal grids, on the train split of the random structures; its policies build train structures
better than held-out ones (a generalization gap, not only a capacity gap). A convolutional Q
network (``--arch cnn`` of ``goalrl.agents.networks``: two 3x3 convolutions of 32 channels over the
state and goal grids stacked as channels, then 64 ReLU units) computes the same local features at
every cell, so what it learns about one place in the grid holds at the others. Here the GDQN+PL
cells train that CNN, same steps, reward, env and evaluation (held-out and train SR of the unseen
recipe), beside the MLP cells of the unseen recipe, whose finished runs are reused (same runs
folder, same configs): only the CNN cells train.

    python recipes/target_stacking_unseen_arch.py --scale default [--blocks 3,4]
        [--variants gdqn+pl,gdqn+pl+w256,gdqn+pl+cnn] [--workers 2]
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # recipes are scripts, not a package

import target_stacking_unseen as unseen  # noqa: E402

from goalrl.agents.config import TrainConfig  # noqa: E402
from goalrl.core.results import write_results  # noqa: E402
from goalrl.core.threads import set_threads  # noqa: E402
from goalrl.experiments.evaluate import FINGERPRINT_EPISODES  # noqa: E402
from goalrl.experiments.parser import recipe_parser  # noqa: E402
from goalrl.experiments.runs import fingerprint_cut, fingerprint_runs, run_dir, run_grid  # noqa: E402

NAME = "target_stacking_unseen_arch"
# variant -> (the unseen recipe's variant it starts from, Q network arch)
VARIANTS = {"gdqn+pl": ("gdqn+pl", "mlp"), "gdqn+pl+w256": ("gdqn+pl+w256", "mlp"),
            "gdqn+pl+cnn": ("gdqn+pl", "cnn")}


def config_for(scale: str, variant: str, blocks: int) -> TrainConfig:
    """The unseen recipe's cell with the variant's Q network (equal configs reuse its runs)."""
    base, arch = VARIANTS[variant]
    return replace(unseen.config_for(scale, base, blocks), arch=arch)


def main(argv: Sequence[str] | None = None) -> int:
    p = recipe_parser(__doc__.splitlines()[0], scales=tuple(unseen.SCALES))
    p.add_argument("--blocks", default="3,4", help="comma-separated block counts (2, 3, 4)")
    p.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated variants")
    p.set_defaults(seeds=1)
    args = p.parse_args(argv)
    set_threads(1)
    blocks, variants = [int(b) for b in args.blocks.split(",")], args.variants.split(",")
    if bad := sorted(set(variants) - set(VARIANTS)) + [str(b) for b in blocks if b not in (2, 3, 4)]:
        p.error(f"unknown variant or block count: {', '.join(bad)}")
    start = time.perf_counter()
    episodes = FINGERPRINT_EPISODES if args.fingerprint else unseen.SCALES[args.scale][1]
    seeds = list(range(args.seeds))
    root = Path(args.runs) / f"{unseen.NAME}_{args.scale}"  # the unseen recipe's: its MLP runs reused
    configs = {f"{n} blocks {v}": config_for(args.scale, v, n) for n in blocks for v in variants}
    if args.fingerprint:
        configs = {label: fingerprint_cut(cfg) for label, cfg in configs.items()}
    summaries = run_grid(configs, seeds, root, workers=args.workers, executor=args.executor,
                         progress=not args.no_progress, reuse_only=args.reuse_only,
                         fingerprint=args.fingerprint)
    rows, missing = [], []
    for n in blocks:
        rows.append(unseen.bound_row(n))
        for v in variants:
            label = f"{n} blocks {v}"
            if (s := summaries[label]) is None:
                missing.append(label)
                continue
            runs = [run_dir(root, label, k) for k in seeds]
            rows.append(unseen.variant_row(f"{n} blocks {v.upper()}", s, runs, n, episodes))
            print(f"{label}: held-out SR {rows[-1].ours['held-out SR']:.3f}, train SR "
                  f"{rows[-1].ours['train SR']:.3f}")
    write_results(NAME, rows, title="Target stacking on unseen structures, MLP vs CNN Q network (ours): SR",
                  config={"scale": args.scale, "seeds": seeds, "blocks": blocks, "variants": variants,
                          "steps": unseen.SCALES[args.scale][0], "episodes": episodes,
                          **({"fingerprint": True} if args.fingerprint else {})},
                  wall_time_s=time.perf_counter() - start, notes=_notes(args.scale, missing),
                  out_dir=args.results, extra=fingerprint_runs(summaries) if args.fingerprint else None)
    return 0


def _notes(scale: str, missing: list[str]) -> str:
    steps, episodes = unseen.SCALES[scale]
    text = (f"Scale {scale}: {steps} training steps per run on the train structures, GDQN+PL (the "
            "unseen recipe's cells: grid backend, 64 envs, 16 updates per batch, vanilla DQN target). "
            "Q networks: MLP of 2 x 64 hidden units (the paper's), 2 x 256 (+W256), or CNN (two "
            "3x3 convolutions of 32 channels, then 64 units). 'held-out SR' / 'train SR': the "
            f"run's best-epoch policy rolled greedily, the first episode of each of {episodes} envs "
            f"of that split (seed {unseen.EVAL_SEED}); 'training run SR' / 'last-10 SR': its own "
            "test epochs on train structures. MLP rows reuse the finished runs of "
            "recipes/target_stacking_unseen.py, so the wall time counts only the CNN training and "
            "the evaluation. The paper has no such experiment.")
    return text + (f" Not run yet: {', '.join(missing)}." if missing else "")


if __name__ == "__main__":
    sys.exit(main())
