"""Benchmark: tower dataset generation, end to end, per stage, for 1 and 2 pool workers and Ray.

For each image size (224 and 800 px) and executor it generates the same small dataset (every scene
group, ``--per-group`` scenes each) into a temporary folder and reports scenes/s (wall clock,
including process start-up), seconds per scene in each stage (sample, simulate, render, encode,
write: worker wall time summed over scenes), CPU seconds per scene where measurable (not for Ray:
its workers are not our children), peak resident memory, and the dataset digest (equal digests:
equal bytes). It projects the paper's scale (16 groups x 1000 scenes) at 224 px on this machine
from the 2-worker wall rate and from CPU per scene / cores. Writes bench/results/generate.json.

    .venv/bin/python bench/generate.py [--per-group 3] [--per-group-800 2] [--no-ray]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from goalrl.core.io import atomic_write_text
from goalrl.core.threads import set_threads
from goalrl.towers.layout import dataset_digest
from goalrl.towers.sampling import SCENE_GROUPS
from goalrl.towers.writer import GenerateConfig, generate

PAPER_SCENES = 16 * 1000  # the paper's 16 groups x 1000 scenes
TARGET_SECONDS = 3600.0  # the paper's scale must take under an hour at 224 px


def _cpu_seconds() -> float:
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def run_case(size: int, per_group: int, workers: int, executor: str, seed: int) -> dict[str, Any]:
    """Generate one dataset in a temporary folder; return its measurements."""
    config = GenerateConfig(groups=SCENE_GROUPS, per_group=per_group, image_size=size, seed=seed)
    tmp = Path(tempfile.mkdtemp(prefix="goalrl-bench-"))
    try:
        cpu0, t0 = _cpu_seconds(), time.perf_counter()
        report = generate(tmp / "data", config, workers=workers, executor=executor, progress=True)
        wall, cpu = time.perf_counter() - t0, _cpu_seconds() - cpu0
        digest = dataset_digest(tmp / "data")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    n = report.built
    return {
        "image_size": size, "executor": executor, "workers": workers, "scenes": n,
        "wall_s": round(wall, 2), "scenes_per_s": round(n / wall, 3),
        "stage_s_per_scene": {k: round(v / n, 4) for k, v in sorted(report.timings.items())},
        "cpu_s_per_scene": None if executor == "ray" else round(cpu / n, 4),
        "towers_sampled_per_scene": round(
            sum(g["towers_sampled"] for g in report.summary["groups"].values()) / n, 3
        ),
        "digest": digest,
    }


def projection(cases: list[dict[str, Any]], cores: int) -> dict[str, Any]:
    """Hours for the paper's scale at 224 px, from the 2-worker wall rate and from CPU / cores."""
    two = [c for c in cases if c["image_size"] == 224 and c["executor"] == "local" and c["workers"] == 2]
    one = [c for c in cases if c["image_size"] == 224 and c["executor"] == "local" and c["workers"] == 1]
    out: dict[str, Any] = {"scenes": PAPER_SCENES, "target_s": TARGET_SECONDS, "cores": cores}
    if two:
        out["from_2_worker_wall_s"] = round(PAPER_SCENES / two[0]["scenes_per_s"], 0)
    if one and one[0]["cpu_s_per_scene"]:
        out["from_cpu_per_scene_s"] = round(PAPER_SCENES * one[0]["cpu_s_per_scene"] / cores, 0)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-group", type=int, default=3, help="scenes per group at 224 px")
    parser.add_argument("--per-group-800", type=int, default=2, help="scenes per group at 800 px")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray cases")
    parser.add_argument("--out", default="bench/results/generate.json")
    args = parser.parse_args()
    set_threads(1)
    os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    executors = [("local", 1), ("local", 2)] + ([] if args.no_ray else [("ray", 2)])
    cases = []
    for size, per_group in ((224, args.per_group), (800, args.per_group_800)):
        for executor, workers in executors:
            cases.append(run_case(size, per_group, workers, executor, args.seed))
            c = cases[-1]
            print(f"{size:4d} px {executor:5s} x{workers}: {c['scenes_per_s']:6.2f} scenes/s  "
                  f"cpu/scene {c['cpu_s_per_scene']}  stages {c['stage_s_per_scene']}", flush=True)
    cores = os.cpu_count() or 1
    peak = max(resource.getrusage(r).ru_maxrss for r in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    result = {
        "benchmark": "generate", "cases": cases, "projection_224px": projection(cases, cores),
        "peak_rss_mb": round(peak / 1024, 1), "load_average_at_end": os.getloadavg(),
        "same_bytes_per_size": {
            str(s): len({c["digest"] for c in cases if c["image_size"] == s}) == 1 for s in (224, 800)
        },
    }
    atomic_write_text(Path(args.out), json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["projection_224px"]), f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
