"""Recipe (ours, beyond the paper): which Q network builds structures never seen in training.

``recipes/target_stacking_unseen.py`` trains the paper's Q network, an MLP over the flattened state
and goal grids, on the train split of the random structures; its policies build train structures
better than held-out ones (a generalization gap, not only a capacity gap). A convolutional Q
network (``--arch cnn`` of ``goalrl.agents.networks``: two 3x3 convolutions of 32 channels over the
state and goal grids stacked as channels, then 64 ReLU units) computes the same local features at
every cell, so what it learns about one place in the grid holds at the others. Here the GDQN+PL
cells train that CNN, same steps, reward, env and evaluation (held-out and train SR of the unseen
recipe), beside the MLP cells of the unseen recipe, whose finished runs are reused (same runs
folder, same configs: ``goalrl.experiments.unseen``): only the CNN cells train.

    python recipes/target_stacking_unseen_arch.py --scale default [--blocks 3,4]
        [--variants gdqn+pl,gdqn+pl+w256,gdqn+pl+cnn] [--workers 2] [--split-by shape|grid]
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from goalrl.experiments.recipe_args import parse_recipe
from goalrl.experiments.runs import write_sweep
from goalrl.experiments.unseen import (
    ARCH_VARIANTS,
    SCALES,
    arch_config_for,
    episodes_of,
    split_by_note,
    split_note,
    split_rows,
    unseen_parser,
    unseen_sweep,
)

NAME = "target_stacking_unseen_arch"


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_recipe(unseen_parser(__doc__.splitlines()[0], ARCH_VARIANTS), argv)
    episodes = episodes_of(args)
    sweep, blocks, variants = unseen_sweep(args, ARCH_VARIANTS, NAME, arch_config_for)
    write_sweep(args, sweep, NAME, split_rows(sweep, blocks, variants, episodes, args.split_by),
                title="Target stacking on unseen structures, MLP vs CNN Q network (ours): SR",
                config={"blocks": blocks, "variants": variants, "steps": SCALES[args.scale][0],
                        "episodes": episodes, "split_by": args.split_by},
                notes=_notes(args.scale, episodes, args.split_by))
    return 0


def _notes(scale: str, episodes: int, split_by: str) -> str:
    return (f"Scale {scale}: {SCALES[scale][0]} training steps per run on the train structures, "
            "GDQN+PL (the unseen recipe's cells: grid backend, 64 envs, 16 updates per batch, "
            "vanilla DQN target). Q networks: MLP of 2 x 64 hidden units (the paper's), 2 x 256 "
            f"(+W256), or CNN (two 3x3 convolutions of 32 channels, then 64 units). "
            f"{split_by_note(split_by)} {split_note(episodes)}; 'training run SR' / 'last-10 SR': its own test epochs on "
            "train structures. The MLP rows are the runs of recipes/target_stacking_unseen.py "
            "(reused when finished: same runs folder and configs); the wall time counts their "
            "training too, not only the CNN's, and the evaluation of every row. The paper has no "
            "such experiment.")


if __name__ == "__main__":
    sys.exit(main())
