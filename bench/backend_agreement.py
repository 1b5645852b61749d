"""Do the grid, pymunk and pybullet backends agree on target-stacking placements? (issue 7 item 2)

Structures: every prefix of every pool target, plus ``--random`` random placements: first the
distinct structures a uniformly random policy releases in TargetStackingEnv (2-4 block pools,
grid backend, the env's default grid; they saturate near 3 000), then structures of 1-4 blocks
dropped at random columns and orientations until first contact, as the env releases them. Each structure is judged by all backends; every disagreement is
printed with its geometry (blocks as orient@(row, col) and the grid) and written to
bench/results/backend_agreement.json.

    nice -n 10 .venv/bin/python bench/backend_agreement.py --random 10000
"""

from __future__ import annotations

import argparse
import json
import time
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
BACKENDS = ("grid", "pymunk", "pybullet")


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--random", type=int, default=10000, help="random placements to add")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    set_threads(1)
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
