"""Env throughput: steps/s of the batched envs, the Gymnasium adapter and TorchRL's GymEnv of it.

Batched rows step as a collector does: a fresh uniformly random action every step
(``action_spec.rand()``) and auto-reset (``step_and_maybe_reset``), on one torch thread; the
Gymnasium rows draw theirs ahead from a seeded generator. Batched stacking
rows first run ``STACKING_WARMUP_ENV_STEPS`` env steps (filling the stability cache, as a training
run does early on), then report the cache hit rate and backend calls of the timed window. Peak memory is
the process's peak resident set so far (``ru_maxrss``); configurations run smallest first, so each
row's peak includes its own. Also (issue 7 item 6) TargetStackingEnv steps/s per physics backend
at N=64 with the stability cache on and off.

    .venv/bin/python bench/envs.py            # full table, writes bench/results/envs.json
    .venv/bin/python bench/envs.py --quick    # a smoke run
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from goalrl.core.io import atomic_write_text
from goalrl.core.provenance import provenance
from goalrl.core.threads import set_threads

RESULTS = Path(__file__).parent / "results" / "envs.json"
SIZES = (1, 64, 1024, 4096, 16384)
WARMUP = 3  # calls before timing
# batched stacking: fill the stability cache first, as a training run does within its first
# minutes (misses in the timed window are still counted and reported)
STACKING_WARMUP_ENV_STEPS = 2_000_000
STACKING_WARMUP_CALLS = (30, 2000)  # (min, max) calls
BACKEND_WARMUP = 200  # calls, for the per-backend N=64 rows (cache on; none with the cache off)
ADAPTER_SIZES = (1, 64)  # one Python object per env: throughput is flat in N beyond this
CORES = {"stacking": ("goalrl/TargetStacking-v0", {"n_blocks": 3}), "navigation": ("goalrl/GridNavigation-v0", {"size": 5})}


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def timed(step: Callable[[int], None], n_envs: int, seconds: float, warmup: int = WARMUP) -> dict:
    """Env steps per wall second and per CPU second of this process, of ``step(i)`` (one call =
    ``n_envs`` env steps) over ``seconds``. On a shared machine the CPU-second rate is the one that
    says what the code costs; the wall rate says what this machine delivered at that load."""
    for i in range(warmup):
        step(i)
    calls, start, cpu = 0, time.perf_counter(), time.process_time()
    while calls < 5 or time.perf_counter() - start < seconds:
        step(warmup + calls)
        calls += 1
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    return {"steps_per_s": calls * n_envs / wall, "steps_per_cpu_s": calls * n_envs / max(cpu, 1e-9)}


def make_core(env: str, n: int, **kwargs):
    from goalrl.envs import make_env

    _, defaults = CORES[env]
    return make_env(env, batch_size=[n], seed=0, **{**defaults, **kwargs})


def bench_batched(env: str, n: int, seconds: float, warmup_cap: int | None = None, **kwargs) -> dict:
    core = make_core(env, n, **kwargs)
    state = {"td": core.reset()}
    torch.manual_seed(0)  # action_spec.rand draws from the global generator

    def step(i: int) -> None:  # a collector's loop: a fresh action every step, then auto-reset
        _, state["td"] = core.step_and_maybe_reset(state["td"].set("action", core.action_spec.rand()))

    if not hasattr(core, "cache_stats"):
        return timed(step, n, seconds)
    lo, hi = STACKING_WARMUP_CALLS
    calls = min(hi if warmup_cap is None else warmup_cap, max(lo, STACKING_WARMUP_ENV_STEPS // n))
    for i in range(calls if core.stability.enabled else 0):
        step(i)
    before = (core.cache_stats.hits, core.cache_stats.misses)
    row = timed(step, n, seconds)
    hits, misses = core.cache_stats.hits - before[0], core.cache_stats.misses - before[1]
    row["cache_hit_rate"] = round(hits / max(hits + misses, 1), 4)
    row["backend_calls"] = misses  # during the timed window
    return row


def bench_adapter(env: str, n: int, seconds: float) -> dict:
    import gymnasium as gym

    import goalrl.envs.gym  # noqa: F401  (registers the ids)

    env_id, kwargs = CORES[env]
    venv = gym.vector.SyncVectorEnv([lambda: gym.make(env_id, **kwargs) for _ in range(n)])
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, venv.single_action_space.n, size=(64, n))
    row = timed(lambda i: venv.step(actions[i % 64]), n, seconds)
    venv.close()
    return row


def bench_torchrl_gymenv(env: str, n: int, seconds: float) -> dict:
    """TorchRL's GymEnv of the adapter; N > 1 as a SerialEnv of N of them (GymEnv's own num_envs
    would start N worker processes)."""
    from torchrl.envs import GymEnv, SerialEnv

    import goalrl.envs.gym  # noqa: F401

    env_id, kwargs = CORES[env]
    wrapped = GymEnv(env_id, **kwargs) if n == 1 else SerialEnv(n, lambda: GymEnv(env_id, **kwargs))
    state = {"td": wrapped.reset()}

    def step(i: int) -> None:
        td = state["td"].set("action", wrapped.action_spec.rand())
        _, state["td"] = wrapped.step_and_maybe_reset(td)

    row = timed(step, n, seconds)
    wrapped.close()
    return row


def throughput_rows(sizes: tuple[int, ...], adapter_sizes: tuple[int, ...], seconds: float) -> list[dict]:
    jobs = [("batched", e, n) for e in CORES for n in sizes]
    jobs += [(k, e, n) for k in ("gymnasium", "torchrl_gymenv") for e in CORES for n in adapter_sizes]
    jobs.sort(key=lambda j: j[2])
    run = {"batched": bench_batched, "gymnasium": bench_adapter, "torchrl_gymenv": bench_torchrl_gymenv}
    rows = []
    for kind, env, n in tqdm(jobs, desc="throughput"):
        row = {"kind": kind, "env": env, "backend": "grid" if env == "stacking" else None, "n_envs": n}
        row.update(run[kind](env, n, seconds))
        row["peak_rss_mb"] = round(peak_rss_mb(), 1)
        rows.append(row)
    return rows


def backend_rows(backends: tuple[str, ...], seconds: float) -> list[dict]:
    rows = []
    for backend in tqdm(backends, desc="backends"):
        for cache in (True, False):
            row = {"kind": "batched", "env": "stacking", "backend": backend, "n_envs": 64, "cache": cache}
            row.update(bench_batched("stacking", 64, seconds, backend=backend, cache=cache, warmup_cap=BACKEND_WARMUP))
            row["peak_rss_mb"] = round(peak_rss_mb(), 1)
            rows.append(row)
    return rows


def print_table(rows: list[dict]) -> None:
    print(f"{'kind':15} {'env':10} {'backend':8} {'cache':5} {'N':>6} {'steps/s':>12} {'steps/cpu-s':>12} {'hit':>6} {'peak MB':>8}")
    for r in rows:
        hit = r.get("cache_hit_rate")
        print(
            f"{r['kind']:15} {r['env']:10} {r['backend'] or '-':8} {str(r.get('cache', '-')):5} "
            f"{r['n_envs']:>6} {r['steps_per_s']:>12,.0f} {r['steps_per_cpu_s']:>12,.0f} {'' if hit is None else f'{hit:.3f}':>6} "
            f"{r['peak_rss_mb']:>8.0f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 1, 64 only, short timings")
    parser.add_argument("--seconds", type=float, default=2.0, help="timing window per row")
    parser.add_argument("--backends", default="grid,pymunk,pybullet", help="for the N=64 cache rows")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    set_threads(1)
    seconds = 0.3 if args.quick else args.seconds
    sizes = (1, 64) if args.quick else SIZES
    rows = throughput_rows(sizes, (1,) if args.quick else ADAPTER_SIZES, seconds)
    rows += backend_rows(tuple(args.backends.split(",")), seconds)
    print_table(rows)
    meta = {
        "torch_threads": torch.get_num_threads(), "load_average": os.getloadavg(),
        "cpu_count": os.cpu_count(), "python": platform.python_version(), "torch": torch.__version__,
        "seconds_per_row": seconds, "policy": "uniform random actions, fresh each step, auto-reset (step_and_maybe_reset)",
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    payload = {"meta": meta, "rows": rows, "provenance": provenance(cells=False)}
    atomic_write_text(args.out, json.dumps(payload, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
