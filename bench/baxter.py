"""Baxter: IK accuracy over the target-stacking grid, controlled reach accuracy, episode cost.

Kinematic error: the IK solution's end-effector distance to every cell corner of the default grid
(columns + 1 by rows + 6 corners in the plane y = 0, up to the top of a standing block on the top
row). Controlled error: after driving the arm there by position control, for ``--reaches`` seeded
random targets. Episode: the scripted 2-block centred stack of tests/test_baxter.py, wall and
simulated seconds, and whether it ended built and stable. Writes bench/results/baxter.json.

    .venv/bin/python bench/baxter.py [--reaches 20] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from goalrl.core.io import atomic_write_text
from goalrl.robot.sim import HZ, BaxterSim
from goalrl.robot.stacking import (
    BlockPlan,
    StackingLayout,
    execute_stacking_episode,
    path_from_moves,
)

RESULTS = Path(__file__).parent / "results" / "baxter.json"


def ik_errors(sim: BaxterSim, layout: StackingLayout) -> np.ndarray:
    xs = layout.origin_x + np.arange(layout.columns + 1) * layout.cell
    zs = np.arange(1, layout.rows + 6) * layout.cell
    return np.array([sim.ik.error((x, 0.0, z)) for x in xs for z in zs])


def reach_errors(sim: BaxterSim, layout: StackingLayout, n: int, rng: np.random.Generator) -> np.ndarray:
    half = layout.columns * layout.cell / 2
    targets = [(rng.uniform(-half, half), 0.0, rng.uniform(layout.cell, layout.rows * layout.cell))
               for _ in range(n)]
    return np.array([sim.reach(t) for t in targets])


def episode() -> dict[str, float | bool]:
    plans = [BlockPlan("lying", path_from_moves((3, 3), ["right"] * 2 + ["down"] * 3)),
             BlockPlan("lying", path_from_moves((7, 3), ["left"] * 2 + ["down"] * 2))]
    start = time.perf_counter()
    with BaxterSim() as sim:
        r = execute_stacking_episode(sim, plans)
        sim_s = sim.steps / HZ
    return {"wall_s": time.perf_counter() - start, "sim_s": sim_s, "built": r.built,
            "stable": r.stable, "max_error_mm": float(r.errors.max() * 1e3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reaches", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    layout = StackingLayout()
    t0 = time.perf_counter()
    sim = BaxterSim()
    load_s = time.perf_counter() - t0
    kin = ik_errors(sim, layout)
    ctl = reach_errors(sim, layout, args.reaches, np.random.default_rng(args.seed))
    sim.close()
    ep = episode()
    out = {"load_s": load_s, "ik_points": len(kin), "ik_median_mm": float(np.median(kin) * 1e3),
           "ik_max_mm": float(kin.max() * 1e3), "reaches": len(ctl),
           "reach_median_mm": float(np.median(ctl) * 1e3), "reach_max_mm": float(ctl.max() * 1e3),
           "episode": ep, "seed": args.seed, "machine": platform.platform()}
    print(f"{'quantity':32s} value")
    for k, v in out.items():
        print(f"{k:32s} {v}")
    atomic_write_text(RESULTS, json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
