"""Bench: how cost grows (env N, learner batch, generation workers and blocks) and where it bends.

Issue 37 item 4: env steps/s vs N, learner ms per update vs batch, dataset scenes/s vs workers
and vs block count.

Three curves, each measured the way its own bench measures one point, by calling that bench's code
(this folder is on ``sys.path`` when the script runs):

1. **env**: steps/s of the batched TargetStackingEnv (3 blocks, grid backend, stability cache
   warmed first) and GridNavigationEnv (5 x 5) at N envs, stepped as ``bench/envs.py`` steps them
   (``envs.bench_batched``: a fresh random action every step, auto-reset, one thread);
2. **learner**: ms per lean learner update (``Learner().learn``, k = 16 updates per replay draw) at
   batch B for each Q network of ``bench/learner.py`` (``learner.net_setup``, ``per_update_ms``);
   the batches alternate within each round, and the median (and the CPU-time median) of the rounds
   is kept;
3. **generate**: dataset scenes/s at 224 px with 1 and 2 pool workers (all 16 groups), and with one
   worker per block count (the 2D and 3D Uni groups of 4, 6, 10, 14 blocks), by
   ``generate.run_case``.

For each curve the JSON stores where it bends: for the env, the first N after which a 4x larger N
gives less than 1.5x the steps per CPU second, and the N where a fit of seconds per call
``a + b N`` has fixed cost = per-env cost (N = a / b); for the learner, the first batch from which
every further doubling grows the CPU ms per update by at least 2^0.7 (about linear), and the batch
where a fit ``a + b B`` has fixed cost = per-transition cost; for generation, the 2-worker speedup
and, over block counts, the log-log slopes of CPU seconds per scene (and of its two factors:
towers simulated per kept scene and simulate seconds per tower) and the first block count from
which cost grows faster than the block count.

    .venv/bin/python bench/scaling.py          # full curves: bench/results/scaling.json, docs/img/scaling.png
    .venv/bin/python bench/scaling.py --quick  # a smoke run (~1 min), written under the temp folder
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import envs as env_bench  # bench/envs.py
import generate as gen_bench  # bench/generate.py
import learner as learner_bench  # bench/learner.py
import numpy as np
import torch

from goalrl.agents import lean
from goalrl.agents.trainer import Learner
from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.core.threads import set_threads
from goalrl.towers.sampling import BLOCK_COUNTS, SCENE_GROUPS

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "scaling.json"
PLOT = ROOT / "docs" / "img" / "scaling.png"

FULL = {
    "env_sizes": (64, 256, 1024, 4096, 16384, 65536), "env_seconds": 2.0, "env_warmup_cap": None,
    "batches": (32, 64, 128, 256, 512, 1024), "nets": tuple(learner_bench.NETS), "rounds": 15,
    "cnn_rounds": 5, "workers": (1, 2), "workers_groups": SCENE_GROUPS, "workers_per_group": 10,
    "blocks": BLOCK_COUNTS, "blocks_per_group": 10,
}
QUICK = {
    "env_sizes": (64, 256, 1024), "env_seconds": 0.3, "env_warmup_cap": 30,
    "batches": (32, 128, 512), "nets": ("mlp64", "cnn"), "rounds": 3, "cnn_rounds": 2,
    "workers": (1, 2), "workers_groups": ("4B-2D-Uni", "4B-3D-Uni"), "workers_per_group": 2,
    "blocks": (4, 14), "blocks_per_group": 1,
}
STAGES = ("sample", "precheck", "simulate", "render", "encode", "write")  # seconds (not counts)
ENV_GROWTH = 1.5  # the env curve has bent once a 4x larger N gives less than this factor
LINEAR_SLOPE = 0.7  # the learner curve grows ~linearly once d log(ms) / d log(B) stays at or above this


# --- where a curve bends -------------------------------------------------------------------------

def loglog_slopes(xs: list[float], ys: list[float]) -> list[float]:
    """d log y / d log x over each segment of the curve."""
    return [math.log(y1 / y0) / math.log(x1 / x0)
            for x0, x1, y0, y1 in zip(xs, xs[1:], ys, ys[1:], strict=False)]


def fit_fixed_plus_linear(xs: list[float], ys: list[float]) -> tuple[float, float]:
    """(a, b) of ``y = a + b x``, least squares on relative errors (each point weighs alike)."""
    x, y = np.asarray(xs, float), np.asarray(ys, float)
    (a, b), *_ = np.linalg.lstsq(np.stack([1 / y, x / y], axis=1), np.ones_like(y), rcond=None)
    return float(a), float(b)


def env_bend(rows: list[dict[str, Any]]) -> dict[str, Any]:
    xs = [r["n_envs"] for r in rows]
    rate = [r["steps_per_cpu_s"] for r in rows]
    growth = [4 ** s for s in loglog_slopes(xs, rate)]  # the factor per 4x N
    knee = next((x for x, g in zip(xs, growth, strict=False) if g < ENV_GROWTH), None)
    a, b = fit_fixed_plus_linear(xs, [n / r for n, r in zip(xs, rate, strict=True)])
    return {
        "growth_per_4x_n": [round(g, 3) for g in growth],
        "knee_n": knee,  # None: still growing >= 1.5x per 4x at the largest N measured
        "fit_s_per_call": {"fixed_us": round(1e6 * a, 2), "per_env_ns": round(1e9 * b, 2)},
        "crossover_n": round(a / b) if b > 0 else None,
        "ceiling_steps_per_cpu_s": round(1 / b) if b > 0 else None,
    }


def learner_bend(rows: list[dict[str, Any]]) -> dict[str, Any]:
    xs = [r["batch"] for r in rows]
    ms = [r["cpu_ms_median"] for r in rows]
    slopes = loglog_slopes(xs, ms)
    linear_from = next((xs[i] for i in range(len(slopes))
                        if all(s >= LINEAR_SLOPE for s in slopes[i:])), None)
    a, b = fit_fixed_plus_linear(xs, ms)
    return {
        "slopes": [round(s, 3) for s in slopes], "linear_from_batch": linear_from,
        "fit_ms": {"fixed_ms": round(a, 4), "per_transition_us": round(1e3 * b, 3)},
        "crossover_batch": round(a / b) if b > 0 and a > 0 else None,
    }


def blocks_bend(rows: list[dict[str, Any]]) -> dict[str, Any]:
    xs = [r["blocks"] for r in rows]
    parts = {
        "cpu_s_per_scene": [r["cpu_s_per_scene"] for r in rows],
        "towers_sampled_per_scene": [r["towers_sampled_per_scene"] for r in rows],
        "simulate_s_per_tower": [r["simulate_s_per_tower"] for r in rows],
    }
    slopes = {k: [round(s, 3) for s in loglog_slopes(xs, v)] for k, v in parts.items()}
    superlinear = next((x for x, s in zip(xs, slopes["cpu_s_per_scene"], strict=False) if s > 1), None)
    growth = {k: round(v[-1] / v[0], 3) for k, v in parts.items()}
    return {"slopes": slopes, "superlinear_from_blocks": superlinear,
            f"growth_{xs[0]}_to_{xs[-1]}_blocks": growth}


# --- the curves ----------------------------------------------------------------------------------

def env_curve(p: dict[str, Any]) -> dict[str, Any]:
    rows = []
    for env in ("stacking", "navigation"):
        for n in p["env_sizes"]:
            row = {"env": env, "n_envs": n,
                   **env_bench.bench_batched(env, n, p["env_seconds"], warmup_cap=p["env_warmup_cap"])}
            row["peak_rss_mb"] = round(env_bench.peak_rss_mb(), 1)
            rows.append(row)
            print(f"env {env:10s} N={n:>6}: {row['steps_per_cpu_s']:>12,.0f} steps/cpu-s", flush=True)
    bends = {env: env_bend([r for r in rows if r["env"] == env]) for env in ("stacking", "navigation")}
    return {"rows": rows, "bends": bends, "seconds_per_point": p["env_seconds"],
            "core": {k: v[1] for k, v in env_bench.CORES.items()}, "backend": "grid (stacking)"}


def learner_curve(p: dict[str, Any]) -> dict[str, Any]:
    rows = []
    for name in p["nets"]:
        cfg, buffer, actor = learner_bench.net_setup(name)
        learner = Learner(actor, cfg)
        assert lean.LeanSteps.of(learner, buffer) is not None, "the lean path does not run"
        for batch in p["batches"]:  # warm-up: Adam's state, the allocator at every size
            learner_bench.per_update_ms(learner, buffer, batch)
        wall: dict[int, list[float]] = {b: [] for b in p["batches"]}
        cpu: dict[int, list[float]] = {b: [] for b in p["batches"]}
        rounds = p["cnn_rounds"] if name == "cnn" else p["rounds"]
        for _ in range(rounds):  # every batch once per round: the machine's load weighs on all alike
            for batch in p["batches"]:
                cpu0 = time.process_time()
                wall[batch].append(learner_bench.per_update_ms(learner, buffer, batch))
                cpu[batch].append(1e3 * (time.process_time() - cpu0) / learner_bench.K)
        for batch in p["batches"]:
            med = statistics.median(cpu[batch])
            rows.append({"net": name, "batch": batch, "k": learner_bench.K, "rounds": rounds,
                         "ms_median": statistics.median(wall[batch]), "ms_best": min(wall[batch]),
                         "cpu_ms_median": med, "cpu_us_per_transition": 1e3 * med / batch})
        print(f"learner {name}: " + ", ".join(f"B={r['batch']} {r['cpu_ms_median']:.3f} ms"
                                              for r in rows if r["net"] == name), flush=True)
    bends = {n: learner_bend([r for r in rows if r["net"] == n]) for n in p["nets"]}
    return {"rows": rows, "bends": bends, "transitions_in_buffer": 8192,
            "nets": {n: learner_bench.NETS[n] for n in p["nets"]}}


def generate_curve(p: dict[str, Any], seed: int) -> dict[str, Any]:
    workers = []
    for w in p["workers"]:
        case = gen_bench.run_case(224, p["workers_per_group"], w, "local", seed, p["workers_groups"])
        busy = sum(v for k, v in case["stage_s_per_scene"].items() if k in STAGES)  # start-up excluded
        case.update(working_scenes_per_s=round(w / busy, 3),
                    startup_s_estimate=round(case["wall_s"] - case["scenes"] * busy / w, 2))
        workers.append(case)
        print(f"generate x{w}: {case['scenes_per_s']:.3f} scenes/s", flush=True)
    lo, hi = workers[0], workers[-1]
    speedup = hi["scenes_per_s"] / lo["scenes_per_s"]
    blocks = []
    for n in p["blocks"]:
        groups = tuple(g for g in SCENE_GROUPS if g.startswith(f"{n}B-") and g.endswith("-Uni"))
        case = gen_bench.run_case(224, p["blocks_per_group"], 1, "local", seed, groups)
        case.update(blocks=n, groups=list(groups), simulate_s_per_tower=round(
            case["stage_s_per_scene"]["simulate"] / case["towers_sampled_per_scene"], 4))
        blocks.append(case)
        print(f"generate {n:2d} blocks: {case['scenes_per_s']:.3f} scenes/s, "
              f"{case['cpu_s_per_scene']} cpu s/scene", flush=True)
    return {
        "workers": {"rows": workers, "groups": list(p["workers_groups"]),
                    "per_group": p["workers_per_group"],
                    "bend": {"speedup": round(speedup, 3), "working_speedup": round(
                                 hi["working_scenes_per_s"] / lo["working_scenes_per_s"], 3),
                             "efficiency": round(speedup * lo["workers"] / hi["workers"], 3),
                             "same_bytes": len({c["digest"] for c in workers}) == 1}},
        "blocks": {"rows": blocks, "per_group": p["blocks_per_group"], "bend": blocks_bend(blocks)},
        "image_size": 224,
    }


# --- output --------------------------------------------------------------------------------------

def print_tables(result: dict[str, Any]) -> None:
    env, lrn, gen = result["env"], result["learner"], result["generate"]
    print("\nenv steps/s (per CPU second; wall in brackets) vs N")
    sizes = sorted({r["n_envs"] for r in env["rows"]})
    print(f"{'env':<11}" + "".join(f"{n:>18}" for n in sizes) + "   knee N  a/b N")
    for name, bend in env["bends"].items():
        cells = [next(r for r in env["rows"] if r["env"] == name and r["n_envs"] == n) for n in sizes]
        print(f"{name:<11}" + "".join(f"{c['steps_per_cpu_s']:>9,.0f} ({c['steps_per_s'] / 1e3:>5,.0f}K)"
                                      for c in cells)
              + f"  {bend['knee_n'] or '> ' + str(sizes[-1]):>7} {bend['crossover_n']:>6}")
    print("\nlearner ms per lean update (CPU median; wall median in brackets) vs batch")
    batches = sorted({r["batch"] for r in lrn["rows"]})
    print(f"{'net':<8}" + "".join(f"{b:>16}" for b in batches) + "  linear from  a/b B")
    for name, bend in lrn["bends"].items():
        cells = [next(r for r in lrn["rows"] if r["net"] == name and r["batch"] == b) for b in batches]
        print(f"{name:<8}" + "".join(f"{c['cpu_ms_median']:>8.3f} ({c['ms_median']:>5.2f})" for c in cells)
              + f"  {bend['linear_from_batch'] or '-':>11} {bend['crossover_batch'] or '-':>6}")
    print("\ngeneration at 224 px vs workers")
    for c in gen["workers"]["rows"]:
        print(f"  {c['workers']} worker(s): {c['scenes_per_s']:.3f} scenes/s ({c['scenes']} scenes, "
              f"{c['cpu_s_per_scene']} CPU s/scene; {c['working_scenes_per_s']:.3f} scenes/s while "
              f"working, start-up about {c['startup_s_estimate']} s)")
    w = gen["workers"]["bend"]
    print(f"  speedup {w['speedup']:.2f}x (efficiency {w['efficiency']:.2f}; while working "
          f"{w['working_speedup']:.2f}x), same bytes: {w['same_bytes']}")
    print("generation at 224 px vs blocks (1 worker, 2D + 3D Uni)")
    print(f"  {'blocks':>6} {'scenes/s':>9} {'CPU s/scene':>12} {'towers/scene':>13} {'sim s/tower':>12} {'render s':>9}")
    for c in gen["blocks"]["rows"]:
        print(f"  {c['blocks']:>6} {c['scenes_per_s']:>9.3f} {c['cpu_s_per_scene']:>12.4f} "
              f"{c['towers_sampled_per_scene']:>13.2f} {c['simulate_s_per_tower']:>12.4f} "
              f"{c['stage_s_per_scene']['render']:>9.4f}")
    b = gen["blocks"]["bend"]
    print(f"  log-log slopes {b['slopes']}; cost superlinear in blocks from: {b['superlinear_from_blocks']}")


def plot(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    env, lrn, gen = result["env"], result["learner"], result["generate"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 8.5))
    a = ax[0, 0]
    for name, bend in env["bends"].items():
        rows = [r for r in env["rows"] if r["env"] == name]
        line, = a.loglog([r["n_envs"] for r in rows], [r["steps_per_cpu_s"] for r in rows], "o-", label=name)
        if bend["knee_n"]:
            a.axvline(bend["knee_n"], color=line.get_color(), ls=":", lw=1)
    a.set(xlabel="N envs", ylabel="env steps per CPU second", title="env steps/s vs N (dotted: knee)")
    a.legend()
    a = ax[0, 1]
    for name in lrn["bends"]:
        rows = [r for r in lrn["rows"] if r["net"] == name]
        xs = [r["batch"] for r in rows]
        line, = a.loglog(xs, [r["cpu_ms_median"] for r in rows], "o-", label=name)
        fit = lrn["bends"][name]["fit_ms"]
        a.loglog(xs, [fit["fixed_ms"] + 1e-3 * fit["per_transition_us"] * x for x in xs], "--",
                 color=line.get_color(), lw=1)
    a.set(xlabel="batch B", ylabel="ms per update (CPU, median)",
          title="lean learner ms per update vs batch (dashed: a + bB)")
    a.set_xticks(xs, [str(x) for x in xs])
    a.minorticks_off()
    a.legend()
    a = ax[1, 0]
    rows = gen["workers"]["rows"]
    ws = [c["workers"] for c in rows]
    a.plot(ws, [c["scenes_per_s"] for c in rows], "o-", label="measured (start-up included)")
    a.plot(ws, [c["working_scenes_per_s"] for c in rows], "s-", label="while working")
    a.plot(ws, [rows[0]["scenes_per_s"] * w / ws[0] for w in ws], "k--", lw=1, label="linear")
    a.set(xlabel="pool workers", ylabel="scenes/s (wall)", xticks=ws, ylim=(0, None),
          title=f"generation (224 px, {len(gen['workers']['groups'])} groups) vs workers")
    a.legend()
    a = ax[1, 1]
    rows = gen["blocks"]["rows"]
    xs = [c["blocks"] for c in rows]
    for key, label in (("cpu_s_per_scene", "CPU s per kept scene"),
                       ("towers_sampled_per_scene", "towers simulated per kept scene"),
                       ("simulate_s_per_tower", "simulate s per tower")):
        a.loglog(xs, [c[key] for c in rows], "o-", label=label)
    a.set(xlabel="blocks per tower", title="generation (224 px, 1 worker) vs blocks")
    a.set_xticks(xs, [str(x) for x in xs])
    a.minorticks_off()
    a.legend()
    fig.suptitle(f"How cost grows (one torch thread; {result['meta']['cpu']}; load {result['meta']['load_average_start'][0]:.1f})",
                 fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="tiny sizes (a smoke run); writes under the temp folder unless --out / --plot")
    parser.add_argument("--seed", type=int, default=0, help="dataset seed")
    parser.add_argument("--out", type=Path, default=None, help=f"default {RESULTS.relative_to(ROOT)}")
    parser.add_argument("--plot", type=Path, default=None, help=f"default {PLOT.relative_to(ROOT)}")
    args = parser.parse_args()
    quick_dir = Path(tempfile.gettempdir()) / "goalrl-scaling-quick"
    out = args.out or (quick_dir / "scaling.json" if args.quick else RESULTS)
    png = args.plot or (quick_dir / "scaling.png" if args.quick else PLOT)
    import goalrl

    if Path(goalrl.__file__).resolve().parents[1] != ROOT:  # e.g. a worktree over another's venv
        print(f"warning: goalrl is imported from {Path(goalrl.__file__).parent}, not this checkout "
              f"(set PYTHONPATH={ROOT} to measure this one)", file=sys.stderr)
    set_threads(1)
    p = QUICK if args.quick else FULL
    t0 = time.perf_counter()
    meta: dict[str, Any] = {
        "quick": args.quick, "torch_threads": torch.get_num_threads(), "cpu_count": os.cpu_count(),
        "cpu": provenance(cells=False)["cpu"], "load_average_start": os.getloadavg(),
        "torch": torch.__version__,
    }
    result: dict[str, Any] = {"bench": "scaling", "meta": meta}
    result["env"] = env_curve(p)
    meta["load_average_after_env"] = os.getloadavg()
    result["learner"] = learner_curve(p)
    meta["load_average_after_learner"] = os.getloadavg()
    result["generate"] = generate_curve(p, args.seed)
    meta["load_average_end"] = os.getloadavg()
    meta["wall_s"] = round(time.perf_counter() - t0, 1)
    result["provenance"] = provenance(cells=False)
    print_tables(result)
    atomic_write_text(out, json.dumps(result, indent=2) + "\n")
    plot(result, png)
    print(f"wrote {out} and {png} ({meta['wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
