"""Benchmark: tower dataset generation, end to end, per stage, for 1 and 2 pool workers and Ray.

For each image size (224 and 800 px) and executor it generates the same small dataset (every scene
group, ``--per-group`` scenes each) into a temporary folder and reports scenes/s (wall clock,
including process start-up), seconds per scene in each stage (sample, simulate, render, encode,
write: worker wall time summed over scenes), CPU seconds per scene where measurable (not for Ray:
its workers are not our children), peak resident memory, and the dataset digest (equal digests:
equal bytes). It projects the paper's scale (16 groups x 1000 scenes) at 224 px on this machine
from the 2-worker wall rate and from CPU per scene / cores. Writes bench/results/generate.json.

``--compare-settle`` instead times the after frame's two rules in one run, on ``--groups`` x
``--per-group`` at 224 px with one worker, alternating old and new ``--rounds`` times (the machine
is shared: alternation spreads its noise over both): ``settle=False`` (a tower kept unstable is
simulated again for the full 2 s from t = 0) and ``settle=True`` (one run that goes on past tau and
stops once every block is at rest). ``--compare-precheck`` does the same for the analytic
pre-check (``precheck=False``: every sampled tower simulated; ``precheck=True``: for a scene
designated unstable, towers that statics show standing, ``goalrl.backends.grid.clearly_stable``,
are skipped) and checks that both give the same bytes; writes bench/results/generate_precheck.json.
``--audit-precheck DATA`` replays every draw of a finished balanced dataset's unstable scenes and
counts kept towers the pre-check would have skipped (none: the dataset is unchanged by it).
``--paper-run DIR`` generates the paper's dataset itself (16 groups x 1000 scenes, 224 px, the
default config, ``--workers`` pool workers) into DIR, end to end, and records wall and CPU time,
the stages, the digest and the load average before and after; writes
bench/results/generate_paper.json (DIR is kept: audit it with ``--audit-precheck DIR``).
``--settle-agreement N`` compares, on the first N unstable
towers of every group, the settle run with the full run at 2 s and at a long horizon (where towers
do come to rest): labels, final poses, simulated seconds. Writes bench/results/generate_settle.json.

    .venv/bin/python bench/generate.py [--per-group 3] [--per-group-800 2] [--no-ray]
    .venv/bin/python bench/generate.py --compare-settle --groups 4B-2D-Uni,14B-3D-Uni --per-group 40
    .venv/bin/python bench/generate.py --compare-precheck --per-group 20
    .venv/bin/python bench/generate.py --audit-precheck data/stability-paper-dropper-n1000-s0-group
    .venv/bin/python bench/generate.py --paper-run data/bench-paper-224 --workers 2
    .venv/bin/python bench/generate.py --settle-agreement 8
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

import numpy as np

from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.core.threads import set_threads
from goalrl.towers.layout import dataset_digest
from goalrl.towers.sampling import SCENE_GROUPS
from goalrl.towers.writer import GenerateConfig, generate

PAPER_SCENES = 16 * 1000  # the paper's 16 groups x 1000 scenes
TARGET_SECONDS = 3600.0  # the paper's scale must take under an hour at 224 px


def _cpu_seconds() -> float:
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def run_case(
    size: int, per_group: int, workers: int, executor: str, seed: int,
    groups: tuple[str, ...] = SCENE_GROUPS, settle: bool = True, precheck: bool = True,
) -> dict[str, Any]:
    """Generate one dataset in a temporary folder; return its measurements."""
    config = GenerateConfig(groups=groups, per_group=per_group, image_size=size, seed=seed,
                            settle=settle, precheck=precheck)
    tmp = Path(tempfile.mkdtemp(prefix="goalrl-bench-"))
    try:
        cpu0, t0 = _cpu_seconds(), time.perf_counter()
        report = generate(tmp / "data", config, workers=workers, executor=executor, progress=True)
        wall, cpu = time.perf_counter() - t0, _cpu_seconds() - cpu0
        digest = dataset_digest(tmp / "data")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    n = report.built
    skipped = report.timings.pop("prechecked_towers", 0.0)
    return {
        "image_size": size, "executor": executor, "workers": workers, "settle": settle,
        "precheck": precheck, "scenes": n,
        "wall_s": round(wall, 2), "scenes_per_s": round(n / wall, 3),
        "stage_s_per_scene": {k: round(v / n, 4) for k, v in sorted(report.timings.items())},
        "towers_prechecked_per_scene": round(skipped / n, 3),
        "cpu_s_per_scene": None if executor == "ray" else round(cpu / n, 4),
        "towers_sampled_per_scene": round(
            sum(g["towers_sampled"] for g in report.summary["groups"].values()) / n, 3
        ),
        "digest": digest,
    }


def paper_run(out: Path, workers: int) -> dict[str, Any]:
    """The paper's scale at 224 px, generated end to end into ``out`` (new or empty)."""
    config = GenerateConfig(groups=SCENE_GROUPS, per_group=1000)  # the paper's 16 x 1000
    load0, cpu0, t0 = os.getloadavg(), _cpu_seconds(), time.perf_counter()
    report = generate(out, config, workers=workers, progress=True)
    wall, cpu = time.perf_counter() - t0, _cpu_seconds() - cpu0
    n = report.built
    skipped = report.timings.pop("prechecked_towers", 0.0)
    return {
        "data": str(out), "scenes": n, "workers": workers, "image_size": config.image_size,
        "camera": config.camera, "precheck": config.precheck, "settle": config.settle,
        "wall_s": round(wall, 1), "target_s": 1800.0, "under_target": wall < 1800.0,
        "scenes_per_s": round(n / wall, 3), "cpu_s_per_scene": round(cpu / n, 4),
        "stage_s_per_scene": {k: round(v / n, 4) for k, v in sorted(report.timings.items())},
        "towers_prechecked": int(skipped),
        "towers_sampled": sum(g["towers_sampled"] for g in report.summary["groups"].values()),
        "digest": dataset_digest(out), "load_average_before": load0,
        "load_average_after": os.getloadavg(),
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


def compare_rule(
    rule: str, groups: tuple[str, ...], per_group: int, seed: int, rounds: int,
) -> dict[str, Any]:
    """The config switch ``rule`` ("settle" or "precheck") off (old) and on (new), alternated
    ``rounds`` times on the same scenes at 224 px with one worker; also whether the bytes agree."""
    cases = []
    for _ in range(rounds):
        for on in (False, True):
            cases.append(run_case(224, per_group, 1, "local", seed, groups, **{rule: on}))
            c = cases[-1]
            print(f"{rule}={on!s:5s}: {c['scenes_per_s']:.3f} scenes/s, simulate "
                  f"{c['stage_s_per_scene']['simulate']:.3f} s/scene, cpu {c['cpu_s_per_scene']} "
                  f"s/scene, towers prechecked {c['towers_prechecked_per_scene']}/scene", flush=True)

    def mean(key: str, on: bool, stage: str | None = None) -> float:
        picked = [c for c in cases if c[rule] == on]
        return sum(c[key][stage] if stage else c[key] for c in picked) / len(picked)

    cpu = {on: mean("cpu_s_per_scene", on) for on in (False, True)}
    rate = {on: mean("scenes_per_s", on) for on in (False, True)}
    sim = {on: mean("stage_s_per_scene", on, "simulate") for on in (False, True)}
    return {
        "rule": rule, "groups": list(groups), "per_group": per_group, "rounds": rounds,
        "cases": cases,
        "cpu_s_per_scene": {"old": round(cpu[False], 4), "new": round(cpu[True], 4)},
        "speedup_cpu": round(cpu[False] / cpu[True], 3),
        "scenes_per_s": {"old": round(rate[False], 3), "new": round(rate[True], 3)},
        "speedup_wall": round(rate[True] / rate[False], 3),
        "simulate_s_per_scene": {"old": round(sim[False], 4), "new": round(sim[True], 4)},
        "speedup_simulate": round(sim[False] / sim[True], 3),
        "same_bytes": len({c["digest"] for c in cases}) == 1,
    }


def audit_precheck(data: Path) -> dict[str, Any]:
    """Replay the tower draws of every scene designated unstable in the dataset ``data``: each
    rejected draw was a tower pybullet found standing, the kept one fell. The pre-check is sound on
    ``data`` iff it never calls the kept tower clearly stable; also: how many draws it would skip,
    and the unstable tree closest to the clear margin (relative support margin)."""
    from goalrl.backends._monitor import scene_scale
    from goalrl.backends.grid import CLEAR_MARGIN, clearly_stable, support_margin
    from goalrl.towers.layout import config_from, read_metadata
    from goalrl.towers.sampling import sample_tower, scene_rng

    config = config_from(read_metadata(data))
    rows = [json.loads(f.read_text()) for f in sorted((data / "records").glob("*.json"))]
    out: dict[str, Any] = {"data": str(data), "clear_margin": CLEAR_MARGIN, "groups": {}}
    for row in (r for r in rows if r["index"] % 2):
        g = out["groups"].setdefault(row["group"], {"scenes": 0, "draws": 0, "skipped": 0,
                                                    "kept_called_stable": 0,
                                                    "kept_tree_margin_max": None})
        rng = scene_rng(config.seed, row["group"], row["index"])
        for attempt in range(1, row["attempts"] + 1):
            scene = sample_tower(row["group"], rng, config.generator)
            if attempt < row["attempts"]:
                g["skipped"] += int(clearly_stable(scene))
                continue
            g["kept_called_stable"] += int(clearly_stable(scene))
            m = support_margin(scene)
            if m is not None:
                rel = m / scene_scale(scene)
                g["kept_tree_margin_max"] = max(rel, g["kept_tree_margin_max"] or -np.inf)
        g["scenes"] += 1
        g["draws"] += row["attempts"]
    groups = out["groups"].values()
    out["sound"] = all(g["kept_called_stable"] == 0 for g in groups)
    out["draws_skipped"] = sum(g["skipped"] for g in groups)
    out["draws"] = sum(g["draws"] for g in groups)
    out["kept_tree_margin_max"] = max(g["kept_tree_margin_max"] or -np.inf for g in groups)
    print(f"pre-check on {data}: sound={out['sound']}, {out['draws_skipped']} of {out['draws']} "
          f"draws of unstable slots skipped; the kept unstable tree closest to standing: "
          f"{out['kept_tree_margin_max']:.4f} smallest block dimensions inside (clear margin "
          f"{CLEAR_MARGIN})", flush=True)
    return out


def settle_agreement(per_group: int, seed: int, horizons: tuple[float, ...]) -> dict[str, Any]:
    """Settle run vs full run on the first ``per_group`` unstable towers of every group."""
    from goalrl.backends import make_backend
    from goalrl.towers.sampling import sample_tower, scene_rng

    backend = make_backend("pybullet")
    towers = []
    for group in SCENE_GROUPS:
        found, i = 0, 0
        while found < per_group and i < 50 * per_group:
            scene = sample_tower(group, scene_rng(seed, group, i))
            i += 1
            if not backend.check_stability(scene).stable:
                towers.append(scene)
                found += 1
    out: dict[str, Any] = {"towers": len(towers)}
    for seconds in horizons:
        rows = [_agreement(backend, scene, seconds) for scene in towers]
        out[f"{seconds:g}s"] = {
            "label_agreement": sum(r[0] for r in rows) / len(rows),
            "max_centre_diff_m": max(r[1] for r in rows),
            "max_angle_diff_rad": max(r[2] for r in rows),
            "settled_share": sum(r[3] for r in rows) / len(rows),
            "simulated_s_mean": {"settle": float(np.mean([r[4] for r in rows])), "full": seconds},
        }
        print(f"{seconds:g} s: {out[f'{seconds:g}s']}", flush=True)
    backend.close()
    return out


def _agreement(backend: Any, scene: Any, seconds: float) -> tuple[bool, float, float, bool, float]:
    """(same label, max centre diff m, max rotation diff rad, stopped as settled, seconds run)."""
    fast = backend.check_stability(scene, seconds=seconds, settle=True)
    full = backend.check_stability(scene, seconds=seconds, early_exit=False)
    centre = float(np.abs(fast.extra["final_centers"] - full.extra["final_centers"]).max())
    dots = np.abs(np.sum(fast.extra["final_quaternions"] * full.extra["final_quaternions"], axis=1))
    angle = float((2 * np.arccos(np.clip(dots, 0.0, 1.0))).max())
    return (fast.stable == full.stable, centre, angle, fast.stop_reason == "settled",
            float(fast.extra["seconds_simulated"]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-group", type=int, default=3, help="scenes per group at 224 px")
    parser.add_argument("--per-group-800", type=int, default=2, help="scenes per group at 800 px")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray cases")
    parser.add_argument("--compare-settle", action="store_true",
                        help="time settle=False against settle=True (see the docstring)")
    parser.add_argument("--compare-precheck", action="store_true",
                        help="time precheck=False against precheck=True (see the docstring)")
    parser.add_argument("--audit-precheck", metavar="DATA", default=None,
                        help="replay the draws of a balanced dataset: would the pre-check skip a "
                             "kept tower? (adds 'audit' to generate_precheck.json)")
    parser.add_argument("--groups", default=",".join(SCENE_GROUPS),
                        help="with --compare-settle / --compare-precheck")
    parser.add_argument("--rounds", type=int, default=2,
                        help="with --compare-settle / --compare-precheck")
    parser.add_argument("--paper-run", metavar="DIR", default=None,
                        help="generate the paper's 16 x 1000 at 224 px into DIR, timed end to end")
    parser.add_argument("--workers", type=int, default=2, help="with --paper-run")
    parser.add_argument("--settle-agreement", type=int, default=0, metavar="N",
                        help="settle vs full run on N unstable towers per group")
    parser.add_argument("--out", default=None, help="default: bench/results/generate[_settle].json")
    args = parser.parse_args()
    set_threads(1)
    if args.paper_run:
        result: dict[str, Any] = {"benchmark": "generate_paper", "provenance": provenance(cells=False),
                  "run": paper_run(Path(args.paper_run), args.workers)}
        print(json.dumps({k: v for k, v in result["run"].items() if k != "stage_s_per_scene"}))
        _write(Path(args.out or "bench/results/generate_paper.json"), result)
        return
    if args.compare_settle or args.settle_agreement:
        result = {"benchmark": "generate_settle"}
        if args.compare_settle:
            groups = tuple(args.groups.split(","))
            result["timing"] = compare_rule("settle", groups, args.per_group, args.seed, args.rounds)
        if args.settle_agreement:
            result["agreement"] = settle_agreement(args.settle_agreement, args.seed, (2.0, 6.0))
        result["load_average_at_end"] = os.getloadavg()
        _write(Path(args.out or "bench/results/generate_settle.json"), result)
        return
    if args.compare_precheck or args.audit_precheck:
        out = Path(args.out or "bench/results/generate_precheck.json")
        result = json.loads(out.read_text()) if out.is_file() else {}
        result.update(benchmark="generate_precheck", provenance=provenance(cells=False))
        if args.compare_precheck:
            groups = tuple(args.groups.split(","))
            result["timing"] = compare_rule("precheck", groups, args.per_group, args.seed, args.rounds)
            result["load_average_at_end"] = os.getloadavg()
        if args.audit_precheck:
            result["audit"] = audit_precheck(Path(args.audit_precheck))
        _write(out, result)
        return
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
        "provenance": provenance(cells=False),
        "same_bytes_per_size": {
            str(s): len({c["digest"] for c in cases if c["image_size"] == s}) == 1 for s in (224, 800)
        },
    }
    print(json.dumps(result["projection_224px"]))
    _write(Path(args.out or "bench/results/generate.json"), result)


def _write(path: Path, result: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(result, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
