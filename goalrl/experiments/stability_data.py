"""The stability recipes' dataset: a thin front of ``goalrl.towers.writer`` (the one writer).

``generate_dataset`` builds (or resumes) the shared 16-group dataset; the writer grows every group
evenly, so a stopped run can be made usable with ``--rebuild-index`` (``index_finished``). The
recipes cache it in ``dataset_folder``: ``<data-root>/stability-<scale>-<generator>-n<N>-s<seed>``,
so a dataset of one generator is never reused for a run of another (folders made before the
generator was in the name, ``stability-<scale>-n<N>-s<seed>``, hold column towers).

    python -m goalrl.experiments.stability_data OUT --per-group N --image-size PX --seed S --workers W
        [--executor local|ray]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from goalrl.core.parallel import EXECUTORS
from goalrl.towers.sampling import DEFAULT_GENERATOR, SCENE_GROUPS
from goalrl.towers.writer import GenerateConfig, generate, index_finished

# Under ``--fingerprint`` a scene is simulated this long at this rate (the recorded datasets: 2 s at
# 1000 Hz): the same code path at an eighth of the physics steps, so a replay fits its budget.
FINGERPRINT_SIMULATION = {"seconds": 1.0, "hz": 250}


def simulation(fingerprint: bool) -> dict[str, Any]:
    """The ``GenerateConfig`` simulation overrides: none, or ``FINGERPRINT_SIMULATION``."""
    return dict(FINGERPRINT_SIMULATION) if fingerprint else {}


def dataset_folder(
    data_root: Path, scale: str, per_group: int, seed: int, generator: str = DEFAULT_GENERATOR
) -> Path:
    """Where the recipes keep the dataset of ``scale``, ``per_group`` scenes, ``seed``, ``generator``."""
    return Path(data_root) / f"stability-{scale}-{generator}-n{per_group}-s{seed}"


def generate_dataset(
    root: Path, per_group: int, image_size: int, seed: int, workers: int,
    groups: tuple[str, ...] = SCENE_GROUPS, progress: bool = True, executor: str = "local",
    generator: str = DEFAULT_GENERATOR, fingerprint: bool = False,
) -> None:
    """Generate (or resume) ``groups`` x ``per_group`` scenes at ``image_size`` px of ``generator``
    towers into ``root`` with ``workers`` processes (``executor="ray"``: Ray tasks);
    ``fingerprint``: at the ``FINGERPRINT_SIMULATION`` length and rate."""
    config = GenerateConfig(groups=groups, per_group=per_group, image_size=image_size, seed=seed,
                            generator=generator, **simulation(fingerprint))
    generate(root, config, workers=workers, executor=executor, progress=progress)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path)
    p.add_argument("--per-group", type=int, required=True)
    p.add_argument("--image-size", type=int, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=1, help="scenes generated at once")
    p.add_argument("--executor", choices=EXECUTORS, default="local", help="local processes or Ray")
    p.add_argument("--rebuild-index", action="store_true",
                   help="only index the scenes finished so far (a stopped run)")
    a = p.parse_args()
    if a.rebuild_index:
        print(f"{index_finished(a.out)} rows")
        return 0
    generate_dataset(a.out, a.per_group, a.image_size, a.seed, a.workers, executor=a.executor)
    return 0


if __name__ == "__main__":
    sys.exit(main())
