"""Recipe (ours, beyond the paper): target stacking on structures never seen in training.

The paper trains and tests on one small pool. Here every policy trains on the train split of the
seeded random structures of ``goalrl.envs.random_targets`` (env ``stacking-unseen``, hundreds of
standing, buildable structures, ``left`` anywhere) and is then rolled greedily on K episodes of
the held-out split, whose structures (split by a hash of their shape up to shift and mirror;
``--split-by grid``: of their absolute grid, as the committed results were) no policy ever saw,
and on K episodes of its own train split for comparison. Variants: GDQN+PL (goal-parameterized, our
placement reward), GDQN+DT (the paper's best shaping), GDQN+DT+HER (hindsight goals: every
structure the agent happens to build becomes a goal) and DQN+PL (goal-free: it cannot know which
structure is asked, so it is bounded by the goal-free bound row); GDQN+PL+3X trains 3 times as
many steps; +W256 widens the Q network's two hidden layers from 64 to 256 units. The training
run's own best-epoch SR (the paper's metric, on train structures) is shown beside.

    python recipes/target_stacking_unseen.py --scale default [--blocks 3,4] [--variants gdqn+pl,dqn+pl]
        [--seeds 1] [--workers 2] [--split-by shape|grid]
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from goalrl.envs.random_targets import random_pool
from goalrl.experiments.recipe_args import RecipeArgs, parse_recipe
from goalrl.experiments.runs import write_sweep
from goalrl.experiments.unseen import (
    SCALES,
    VARIANTS,
    config_for,
    episodes_of,
    split_by_note,
    split_note,
    split_rows,
    unseen_parser,
    unseen_sweep,
)

NAME = "target_stacking_unseen"


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_recipe(unseen_parser(__doc__.splitlines()[0], VARIANTS), argv)
    episodes = episodes_of(args)
    sweep, blocks, variants = unseen_sweep(args, VARIANTS, NAME, config_for)
    sizes = {n: {split: len(random_pool(n, split, split_by=args.split_by))
                 for split in ("train", "test")} for n in blocks}
    write_sweep(args, sweep, NAME, split_rows(sweep, blocks, variants, episodes, args.split_by),
                title="Target stacking on structures never seen in training (ours): SR",
                config={"blocks": blocks, "variants": variants, "steps": SCALES[args.scale][0],
                        "episodes": episodes, "pool_sizes": sizes, "split_by": args.split_by},
                notes=_notes(args, sizes, episodes))
    return 0


def _notes(args: RecipeArgs, sizes: dict[int, dict[str, int]], episodes: int) -> str:
    steps = SCALES[args.scale][0]
    pools = "; ".join(f"{n} blocks: {s['train']} train / {s['test']} held-out structures"
                      for n, s in sizes.items())
    return (f"Scale {args.scale}: {steps} training steps per run ({3 * steps} for +3X) on the train "
            "structures (grid backend, "
            "the stacking env's defaults: 64 envs, 16 updates per batch, vanilla DQN target, an "
            "MLP of 2 x 64 hidden units, 2 x 256 for +W256); "
            f"{pools}. {split_by_note(args.split_by)} {split_note(episodes)}; 'training run SR' / "
            "'last-10 SR': the run's own test epochs on train "
            "structures (best epoch, the paper's metric; mean of the last 10). Goal-free bound: at "
            "most one structure per orientation sequence can be built by a policy that does not "
            "see the goal (an upper bound; the exhaustive ceiling of goalrl.envs.ceiling does not "
            "scale to these pools). The paper has no such experiment.")


if __name__ == "__main__":
    sys.exit(main())
