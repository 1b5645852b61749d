"""Do the grid, pymunk and pybullet backends agree on target-stacking placements? (issue 7 item 2)

Structures: every prefix of every pool target, plus ``--random`` random placements: first the
distinct structures a uniformly random policy releases in TargetStackingEnv (2-4 block pools,
grid backend, the env's default grid; they saturate near 3 000), then structures of 1-4 blocks
dropped at random columns and orientations until first contact, as the env releases them. Each structure is judged by all backends; every disagreement is
printed with its geometry (blocks as orient@(row, col) and the grid) and written to
bench/results/backend_agreement.json.

    nice -n 10 .venv/bin/python bench/backend_agreement.py --random 10000

``--towers N`` (issue 38) asks the same of the paper's towers instead: N towers of every one of
the 16 scene groups (``goalrl.towers.sample_tower``, seed ``--seed``) labelled by every engine in
``--engines`` (pymunk on the 2D groups only) with the default check (2 s at 1000 Hz, early exit);
per group the agreement of every pair, the towers where any two disagree sorted by how close to a
knife edge they are (``goalrl.backends.grid.equilibrium_margin``), and towers per CPU-second of
every engine; JSON with provenance in bench/results/tower_agreement.json:

    nice -n 10 .venv/bin/python bench/backend_agreement.py --towers 200 --workers 2
"""

from __future__ import annotations

import argparse
import itertools
import json
import resource
import time
from importlib.metadata import version
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from goalrl.backends import make_backend
from goalrl.core.io import atomic_write_text
from goalrl.core.threads import set_threads
from goalrl.envs import TargetStackingEnv
from goalrl.envs.blocks import (
    BLOCK_COLS,
    BLOCK_ROWS,
    ORIENT_NAMES,
    block_cells,
    decode,
    encode,
    paint,
    scene_of,
)
from goalrl.envs.targets import DEFAULT_GRID_SIZE, TARGET_POOLS

RESULTS = Path(__file__).parent / "results" / "backend_agreement.json"
TOWER_RESULTS = Path(__file__).parent / "results" / "tower_agreement.json"
BACKENDS = ("grid", "pymunk", "pybullet")
TOWER_ENGINES = ("grid", "pymunk", "pybullet", "mujoco")
ENGINE_PACKAGES = {"pymunk": "pymunk", "pybullet": "pybullet", "mujoco": "mujoco"}


def pool_structures(grid_size: tuple[int, int]) -> list[tuple[str, list[int]]]:
    """(label, block codes) of every prefix of every pool target."""
    out = []
    for n, pool in sorted(TARGET_POOLS.items()):
        for t in pool:
            codes = [encode(*p, grid_size) for p in t.placements(grid_size)]
            out += [(f"{t.name}[:{k}]", codes[:k]) for k in range(1, n + 1)]
    return out


def random_structures(count: int, seed: int, n_envs: int = 256) -> list[tuple[str, list[int]]]:
    """Distinct structures released by a random policy, spread over the 2-4 block pools.

    Each pool size is asked for an equal share of what is still missing (2 blocks make only a few
    hundred distinct structures; 3 and 4 make up the rest).
    """
    found: dict[tuple[int, ...], str] = {}
    gen = torch.Generator().manual_seed(seed)
    sizes = (2, 3, 4)
    for i, n_blocks in enumerate(sizes):
        goal = len(found) + -(-(count - len(found)) // (len(sizes) - i))
        env = TargetStackingEnv(n_blocks=n_blocks, batch_size=[n_envs], seed=seed + n_blocks)
        td = env.reset()
        for step in range(1, 5001):
            action = torch.randint(0, 3, (n_envs,), generator=gen)
            _, td = env.step_and_maybe_reset(td.set("action", action))
            if step % 50 and step < 5000:
                continue
            for codes, _ in env.stability.structures():
                found.setdefault(tuple(sorted(codes)), f"random-{n_blocks}")
            if len(found) >= goal:
                break
    return [(label, list(codes)) for codes, label in list(found.items())[:count]]


def dropped_structures(
    count: int, seed: int, grid_size: tuple[int, int], skip: set[tuple[int, ...]]
) -> list[tuple[str, list[int]]]:
    """``count`` distinct structures (not in ``skip``) of 1-4 blocks, each dropped straight down
    from the top at a random column and orientation until its first contact, as the env releases."""
    rng = np.random.default_rng(seed)
    found: dict[tuple[int, ...], str] = {}
    while len(found) < count:
        n = int(rng.integers(1, 5))
        grid, codes = np.zeros(grid_size, dtype=np.uint8), []
        for _ in range(n):
            orient = int(rng.integers(2))
            col = int(rng.integers(0, grid_size[1] - BLOCK_COLS[orient] + 1))
            row = drop_row(grid, orient, col)
            if row is None:
                break
            for r, c in block_cells(orient, row, col):
                grid[r, c] = 1
            codes.append(encode(orient, row, col, grid_size))
        key = tuple(sorted(codes))
        if key not in skip:
            found.setdefault(key, f"drop-{len(codes)}")
    return [(label, list(codes)) for codes, label in found.items()]


def drop_row(grid: np.ndarray, orient: int, col: int) -> int | None:
    """Row where a block dropped at ``col`` first touches the ground or the structure (None: no room)."""
    h = grid.shape[0]
    rows, cols = BLOCK_ROWS[orient], slice(col, col + BLOCK_COLS[orient])
    if grid[:rows, cols].any():
        return None
    row = 0
    while row + rows < h and not grid[row + rows, cols].any():
        row += 1
    return row


def judge(structures: list[tuple[str, list[int]]], grid_size: tuple[int, int]) -> list[dict]:
    backends = {name: make_backend(name) for name in BACKENDS}
    rows = []
    for label, codes in tqdm(structures, desc="structures"):
        placements = [decode(c, grid_size) for c in codes]
        scene = scene_of(placements, grid_size)
        verdicts = {name: bool(b.check_stability(scene).stable) for name, b in backends.items()}
        rows.append({"label": label, "placements": placements, **verdicts})
    for b in backends.values():
        b.close()
    return rows


def classify(placements: list[tuple[int, int, int]], grid_size: tuple[int, int]) -> str:
    """Why backends may differ: "side contact" (a block touches another side by side: the grid LP
    can hold it by pre-loaded friction), "knife edge" (a tree whose carried centre of mass lies
    exactly over a support edge), "multi support" or "other" (neither)."""
    owner = np.full(grid_size, -1)
    for k, (o, r, c) in enumerate(placements):
        for rr, cc in block_cells(o, r, c):
            owner[rr, cc] = k
    side = (owner[:, :-1] >= 0) & (owner[:, 1:] >= 0) & (owner[:, :-1] != owner[:, 1:])
    if side.any():
        return "side contact"
    h = grid_size[0]
    below = {}
    for k, (o, r, c) in enumerate(placements):
        bottom = r + BLOCK_ROWS[o]
        under = {-1} if bottom == h else set(owner[bottom, c : c + BLOCK_COLS[o]].tolist()) - {-1}
        if len(under) != 1:
            return "multi support"
        below[k] = under.pop()
    mass = [BLOCK_ROWS[o] * BLOCK_COLS[o] * 1.0 for o, _, _ in placements]
    moment = [m * (c + BLOCK_COLS[o] / 2) for m, (o, _, c) in zip(mass, placements, strict=True)]
    for k in sorted(range(len(placements)), key=lambda i: placements[i][1]):  # top first
        if below[k] >= 0:
            mass[below[k]] += mass[k]
            moment[below[k]] += moment[k]
    for k, (o, _, c) in enumerate(placements):
        if below[k] < 0:
            continue
        so, _, sc = placements[below[k]]
        lo, hi = max(c, sc), min(c + BLOCK_COLS[o], sc + BLOCK_COLS[so])
        if moment[k] / mass[k] in (lo, hi):
            return "knife edge"
    return "other"


def describe(row: dict, grid_size: tuple[int, int]) -> str:
    blocks = ", ".join(f"{ORIENT_NAMES[o]}@({r},{c})" for o, r, c in row["placements"])
    grid = paint(row["placements"], grid_size)
    art = "\n".join("    " + "".join("#" if v else "." for v in line) for line in grid)
    verdicts = " ".join(f"{b}={'stable' if row[b] else 'collapse'}" for b in BACKENDS)
    return f"{row['label']}: {blocks} [{row['kind']}]\n  {verdicts}\n{art}"


def _kinds(rows: list[dict]) -> dict[str, int]:
    """Counts of (kind, verdicts) among disagreements, e.g. "side contact: grid=S pymunk=C ..."."""
    out: dict[str, int] = {}
    for r in rows:
        key = f"{r['kind']}: " + " ".join(f"{b}={'S' if r[b] else 'C'}" for b in BACKENDS)
        out[key] = out.get(key, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


# --- the paper's towers (issue 38) -------------------------------------------------------------


def tower(group: str, seed: int, index: int):
    """Tower ``index`` of ``group``: the same scene in every process (its own generator)."""
    from goalrl.towers.sampling import sample_tower, scene_rng

    return sample_tower(group, scene_rng(seed, group, index))


def applies(engine: str, group: str) -> bool:
    """pymunk simulates single-layer (2D) scenes only."""
    return engine != "pymunk" or "-2D-" in group


def label_job(job: tuple[str, str, int, int]) -> dict:
    """Label towers 0..n-1 of one group with one engine; CPU and wall seconds of the labelling."""
    engine, group, n, seed = job
    set_threads(1)
    backend = make_backend(engine)
    scenes = [tower(group, seed, i) for i in range(n)]
    stable, disp, reasons = [], [], []
    cpu0, wall0 = time.process_time(), time.perf_counter()
    for scene in scenes:
        r = backend.check_stability(scene)
        stable.append(bool(r.stable))
        disp.append(round(float(r.max_displacement), 5))
        reasons.append(r.stop_reason)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    backend.close()
    return {"engine": engine, "group": group, "stable": stable, "max_displacement": disp,
            "stop_reasons": reasons, "cpu_s": cpu, "wall_s": wall}


def _cost(job: tuple[str, str, int, int]) -> float:
    """Rough relative cost, so the pool starts the long jobs first."""
    engine, group, n, _ = job
    per = {"grid": 0.01, "pymunk": 0.1, "pybullet": 1.0, "mujoco": 0.3}.get(engine, 1.0)
    return per * n * int(group.split("B-")[0])


def tower_agreement(engines: tuple[str, ...], per_group: int, seed: int, workers: int) -> dict:
    """Every engine on ``per_group`` towers of every scene group: labels, agreement, disagreements."""
    from goalrl.backends.grid import analytic_stable, contact_kind, equilibrium_margin
    from goalrl.towers.sampling import SCENE_GROUPS

    jobs = [(e, g, per_group, seed) for g in SCENE_GROUPS for e in engines if applies(e, g)]
    jobs.sort(key=_cost, reverse=True)
    with get_context("spawn").Pool(workers) as pool:
        done = list(tqdm(pool.imap_unordered(label_job, jobs), total=len(jobs), desc="engine x group"))
    runs = {(d["engine"], d["group"]): d for d in done}
    groups: dict[str, dict] = {}
    disagree: list[dict] = []
    for g in SCENE_GROUPS:
        here = [e for e in engines if applies(e, g)]
        pairs = {f"{a}-{b}": sum(x == y for x, y in zip(runs[a, g]["stable"], runs[b, g]["stable"],
                                                        strict=True)) / per_group
                 for a, b in itertools.combinations(here, 2)}
        groups[g] = {
            "engines": here,
            "stable_fraction": {e: sum(runs[e, g]["stable"]) / per_group for e in here},
            "pair_agreement": pairs,
            "towers_per_cpu_s": {e: round(per_group / max(runs[e, g]["cpu_s"], 1e-9), 1) for e in here},
            "towers_per_wall_s": {e: round(per_group / max(runs[e, g]["wall_s"], 1e-9), 1) for e in here},
        }
        for i in range(per_group):
            labels = {e: runs[e, g]["stable"][i] for e in here}
            if len(set(labels.values())) > 1:
                scene = tower(g, seed, i)
                margin = equilibrium_margin(scene)
                disagree.append({
                    "group": g, "index": i, "margin_m": None if margin is None else round(margin, 6),
                    "kind": contact_kind(scene), "grid_rule": analytic_stable(scene)[1],
                    "labels": labels,
                    "max_displacement_m": {e: runs[e, g]["max_displacement"][i] for e in here if e != "grid"},
                })
    disagree.sort(key=lambda r: (r["margin_m"] is None, abs(r["margin_m"] or 0.0)))
    overall = {}
    for a, b in itertools.combinations(engines, 2):
        for depth in ("2D", "3D"):
            gs = [g for g in SCENE_GROUPS if f"-{depth}-" in g and applies(a, g) and applies(b, g)]
            if gs:
                overall[f"{a}-{b} {depth}"] = sum(groups[g]["pair_agreement"][f"{a}-{b}"] for g in gs) / len(gs)
    return {"groups": groups, "overall_pair_agreement": overall, "disagreements": disagree,
            "disagreement_count": len(disagree)}


def _group_table(report: dict, key: str, columns: list[str] | tuple[str, ...], fmt: str) -> None:
    """A markdown table of ``report["groups"][g][key][column]`` per group ('-' where absent)."""
    print("| group | " + " | ".join(columns) + " |")
    print("|---|" + "---|" * len(columns))
    for g, row in report["groups"].items():
        cells = [fmt.format(row[key][c]) if c in row[key] else "-" for c in columns]
        print(f"| {g} | " + " | ".join(cells) + " |")


def print_towers(report: dict, engines: tuple[str, ...]) -> None:
    pairs = [f"{a}-{b}" for a, b in itertools.combinations(engines, 2)]
    print("\n## agreement per group (fraction of towers with equal labels)\n")
    _group_table(report, "pair_agreement", pairs, "{:.3f}")
    print("\n## towers per CPU-second\n")
    _group_table(report, "towers_per_cpu_s", engines, "{:.1f}")
    print(f"\n{report['disagreement_count']} towers with disagreeing labels; the closest to a knife edge:")
    for r in report["disagreements"][:20]:
        labels = " ".join(f"{e}={'S' if v else 'U'}" for e, v in r["labels"].items())
        print(f"  {r['group']} #{r['index']}: margin {r['margin_m']} m [{r['kind']}, grid {r['grid_rule']}] {labels}")


def towers_main(args: argparse.Namespace) -> None:
    from goalrl.backends.base import BACKENDS as REGISTRY
    from goalrl.core.provenance import provenance

    engines = tuple(args.engines)
    for e in engines:
        REGISTRY.get(e)  # the engine modules join the provenance's code record
    start = time.perf_counter()
    report = tower_agreement(engines, args.towers, args.seed, args.workers)
    print_towers(report, engines)
    report = {
        "benchmark": "tower_agreement", "seed": args.seed, "towers_per_group": args.towers,
        "engines": list(engines), "check": "default: 2 s at 1000 Hz, tau = 0.1 x smallest block "
        "dimension, early exit", "workers": args.workers,
        "engine_versions": {e: version(ENGINE_PACKAGES[e]) for e in engines if e in ENGINE_PACKAGES},
        **report,
        "wall_time_s": round(time.perf_counter() - start, 1),
        "driver_peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "provenance": provenance(cells=False),
    }
    out = args.out or TOWER_RESULTS
    atomic_write_text(out, json.dumps(report, indent=2))
    print(f"wrote {out}")


def main() -> None:
    global BACKENDS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--random", type=int, default=10000, help="random placements to add")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None,
                        help=f"default {RESULTS} (--towers: {TOWER_RESULTS})")
    parser.add_argument("--engines", type=lambda v: v.split(","), default=None,
                        help=f"comma-separated backends (default {','.join(BACKENDS)}; --towers: "
                        f"{','.join(TOWER_ENGINES)})")
    parser.add_argument("--towers", type=int, default=None,
                        help="judge N towers of every scene group instead of stacking structures")
    parser.add_argument("--workers", type=int, default=1, help="processes (--towers)")
    args = parser.parse_args()
    set_threads(1)
    if args.towers is not None:
        args.engines = args.engines or list(TOWER_ENGINES)
        towers_main(args)
        return
    BACKENDS = tuple(args.engines or BACKENDS)
    args.out = args.out or RESULTS
    grid_size = DEFAULT_GRID_SIZE
    start = time.perf_counter()
    played = random_structures(args.random, args.seed)
    seen = {tuple(sorted(c)) for _, c in played}
    dropped = dropped_structures(args.random - len(played), args.seed, grid_size, seen)
    structures = pool_structures(grid_size) + played + dropped
    rows = judge(structures, grid_size)
    disagree = [r for r in rows if len({r[b] for b in BACKENDS}) > 1]
    for r in disagree:
        r["kind"] = classify(r["placements"], grid_size)
    for r in disagree:
        print(describe(r, grid_size))
    pool_rows = [r for r in rows if not r["label"].startswith(("random", "drop"))]
    summary = {
        "structures": len(rows), "pool_prefixes": len(pool_rows),
        "pool_disagreements": sum(len({r[b] for b in BACKENDS}) > 1 for r in pool_rows),
        "disagreements": len(disagree),
        "disagreement_kinds": _kinds(disagree),
        "stable_fraction": {b: sum(r[b] for r in rows) / len(rows) for b in BACKENDS},
        "pairwise_agreement": {
            f"{a}-{b}": sum(r[a] == r[b] for r in rows) / len(rows)
            for i, a in enumerate(BACKENDS) for b in BACKENDS[i + 1 :]
        },
        "seconds": round(time.perf_counter() - start, 1), "seed": args.seed, "grid_size": list(grid_size),
    }
    print(json.dumps(summary, indent=2))
    atomic_write_text(args.out, json.dumps({"summary": summary, "disagreements": disagree}, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
