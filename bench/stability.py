"""Stability backends benchmark: towers/s, early exit vs full run, label agreement between backends.

    .venv/bin/python bench/stability.py                   # 320 2D + 64 3D towers (~5 min)
    .venv/bin/python bench/stability.py --quick           # 48 2D + 16 3D towers (~1 min)
    .venv/bin/python bench/stability.py --per-group 125   # the 1000-tower early-exit set (~15 min)

Towers come from goalrl.towers.sampling.sample_tower: groups {4,6,10,14}B-2D-{Uni,NonUni} for every
backend (pymunk simulates single-layer scenes only) and {4,6,10,14}B-3D-Uni for grid and pybullet.
Every simulating backend runs each tower twice: the full 2 s at 1000 Hz and with early exit.
Prints a table and writes bench/results/stability.json (peak resident memory included).
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from goalrl.backends import make_backend
from goalrl.backends.grid import support_margin
from goalrl.core.io import atomic_write_text
from goalrl.core.tables import markdown_table
from goalrl.core.threads import set_threads
from goalrl.scene import Block, Scene
from goalrl.towers.sampling import sample_tower, scene_rng

SIZES = (4, 6, 10, 14)
SIM_BACKENDS = ("pymunk", "pybullet")
SIZE = (3.0, 1.0, 1.0)  # m: the paper's block, long side along x
KNIFE_PERCENT = (-5, -3, -2, -1, -0.5, 0.5, 1, 2, 3, 5)  # % of the block length past the edge
DISP_BINS = (0.0, 0.001, 0.01, 0.03, 0.05, 0.1, 0.2, 0.3, 1.0, 100.0)  # m: tau evidence bins
OUT = Path(__file__).parent / "results" / "stability.json"


@dataclass
class Run:
    """Labels and timings of one backend / mode over a list of towers."""

    stable: np.ndarray  # (T,) bool
    max_disp: np.ndarray  # (T,) m
    seconds: np.ndarray  # (T,) wall-clock s per tower
    cpu: np.ndarray  # (T,) CPU s per tower (this process; fair on a shared machine)
    reasons: list[str]
    steps: list[int]


def towers(depth: str, sizings: tuple[str, ...], per_group: int, seed: int) -> dict[int, list[Scene]]:
    """``per_group`` towers of every {n}B-{depth}-{sizing} group, keyed by block count."""
    out: dict[int, list[Scene]] = {}
    for n in SIZES:
        groups = [f"{n}B-{depth}-{s}" for s in sizings]
        out[n] = [_tower(g, seed, i) for g in groups for i in range(per_group)]
    return out


def _tower(group: str, seed: int, index: int) -> Scene:
    scene = sample_tower(group, scene_rng(seed, group, index))
    scene.meta["index"] = index
    return scene


def run(backend_name: str, scenes: list[Scene], early_exit: bool, desc: str) -> Run:
    """Label ``scenes`` with one backend object (reused across towers, as in data generation)."""
    backend = make_backend(backend_name)
    stable, disp, secs, cpu, reasons, steps = [], [], [], [], [], []
    for scene in tqdm(scenes, desc=desc, leave=False, file=sys.stderr):
        t0, c0 = time.perf_counter(), time.process_time()
        r = backend.check_stability(scene, early_exit=early_exit)
        secs.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        stable.append(r.stable)
        disp.append(r.max_displacement)
        reasons.append(r.stop_reason)
        steps.append(r.steps)
    backend.close()
    return Run(np.array(stable), np.array(disp), np.array(secs), np.array(cpu), reasons, steps)


def speed_rows(runs: dict[tuple[str, str, int], Run]) -> list[dict[str, object]]:
    """One row per (backend, mode, block count): towers/s, share stable, stop reasons."""
    rows: list[dict[str, object]] = []
    for (name, mode, n), r in runs.items():
        rows.append({
            "backend": name, "mode": mode, "blocks": n, "towers": len(r.stable),
            "towers_per_s": round(len(r.stable) / r.seconds.sum(), 1),
            "towers_per_cpu_s": round(len(r.stable) / max(r.cpu.sum(), 1e-9), 1),
            "ms_per_tower": round(1000 * r.seconds.mean(), 2),
            "stable_share": round(float(r.stable.mean()), 3),
            "stop_reasons": {k: r.reasons.count(k) for k in sorted(set(r.reasons))},
        })
    return rows


def agreement(a: np.ndarray, b: np.ndarray) -> float:
    """Share of towers on which two label arrays agree."""
    return float((a == b).mean())


def concat(runs: dict[tuple[str, str, int], Run], name: str, mode: str) -> Run:
    """All block counts of one backend / mode in one Run (towers in SIZES order)."""
    parts = [runs[(name, mode, n)] for n in SIZES]
    return Run(
        np.concatenate([p.stable for p in parts]), np.concatenate([p.max_disp for p in parts]),
        np.concatenate([p.seconds for p in parts]), np.concatenate([p.cpu for p in parts]),
        [x for p in parts for x in p.reasons], [x for p in parts for x in p.steps],
    )


def pair_agreements(runs: dict[tuple[str, str, int], Run], names: list[str]) -> dict[str, float]:
    """Full-run (analytic for grid) label agreement of every pair of backends."""
    full = {n: concat(runs, n, "analytic" if n == "grid" else "full") for n in names}
    return {
        f"{a} vs {b}": round(agreement(full[a].stable, full[b].stable), 4)
        for i, a in enumerate(names) for b in names[i + 1 :]
    }


def tau_evidence(runs: dict[tuple[str, str, int], Run], name: str) -> dict[str, object]:
    """Full-run displacement histograms of analytically stable / unstable towers (m bins)."""
    grid, full = concat(runs, "grid", "analytic"), concat(runs, name, "full")
    hist = {
        label: np.histogram(full.max_disp[mask], bins=DISP_BINS)[0].tolist()
        for label, mask in (("analytic_stable", grid.stable), ("analytic_unstable", ~grid.stable))
    }
    return {"bins_m": [str(b) for b in DISP_BINS], **hist}


def bench_set(
    label: str, sets: dict[int, list[Scene]], names: list[str]
) -> dict[tuple[str, str, int], Run]:
    """Run every backend (and mode) in ``names`` on every block count of one tower set."""
    runs: dict[tuple[str, str, int], Run] = {}
    for n in SIZES:
        runs[("grid", "analytic", n)] = run("grid", sets[n], True, f"{label} grid {n}B")
        for name in (x for x in names if x != "grid"):
            for mode in ("full", "early"):
                runs[(name, mode, n)] = run(name, sets[n], mode == "early", f"{label} {name} {mode} {n}B")
    return runs


def per_tower(
    sets: dict[int, list[Scene]], runs: dict[tuple[str, str, int], Run], names: list[str]
) -> list[dict[str, object]]:
    """One record per tower: group, index, support margin (m) and every run's label / disp / steps."""
    scenes = [sc for n in SIZES for sc in sets[n]]
    modes = [(n, m) for n in names for m in (("analytic",) if n == "grid" else ("full", "early"))]
    joined = {f"{n}/{m}": concat(runs, n, m) for n, m in modes}
    out: list[dict[str, object]] = []
    for k, sc in enumerate(scenes):
        margin = support_margin(sc)
        rec: dict[str, object] = {"group": sc.meta["group"], "index": sc.meta["index"],
                                  "margin_m": None if margin is None else round(margin, 5)}
        for key, r in joined.items():
            rec[key] = [bool(r.stable[k]), round(float(r.max_disp[k]), 4), r.steps[k]]
        out.append(rec)
    return out


def disagreements(records: list[dict[str, object]]) -> dict[str, object]:
    """Towers whose labels differ between any two runs, and the largest |support margin| among them."""
    keys = [k for k in records[0] if "/" in k] if records else []
    odd = [r for r in records if len({r[k][0] for k in keys}) > 1]  # type: ignore[index]
    margins = [abs(r["margin_m"]) for r in odd if r["margin_m"] is not None]  # type: ignore[arg-type]
    return {"count": len(odd), "max_abs_margin_m": max(margins, default=None),
            "towers": [{k: r[k] for k in ("group", "index", "margin_m")} for r in odd]}


def summarize(label: str, runs: dict[tuple[str, str, int], Run], names: list[str]) -> dict:
    """Speed rows, pairwise agreement, early-exit agreement and speed-up for one tower set."""
    sims = [n for n in names if n != "grid"]
    early = {}
    for name in sims:
        full, fast = concat(runs, name, "full"), concat(runs, name, "early")
        early[name] = {
            "agreement": round(agreement(full.stable, fast.stable), 4),
            "towers": len(full.stable),
            "speedup": round(float(full.seconds.sum() / fast.seconds.sum()), 2),
            "cpu_speedup": round(float(full.cpu.sum() / fast.cpu.sum()), 2),
        }
    return {
        "set": label, "speed": speed_rows(runs), "pair_agreement": pair_agreements(runs, names),
        "early_exit": early, "tau_evidence": {n: tau_evidence(runs, n) for n in sims},
    }


def knife_scenes() -> dict[str, Scene]:
    """Knife edges: a combined centre of mass ``f`` (% of the 3 m block length) past an edge.

    "overhang": one block on another. "stepped": three blocks stepped out over a base block, so
    only the carried load of the base decides (each upper block alone sits well inside).
    """
    out: dict[str, Scene] = {}
    for f in KNIFE_PERCENT:
        x = 1.5 + 3 * f / 100  # where the combined centre of mass sits (edge at 1.5 m)
        out[f"overhang {f:+g}%"] = Scene((Block((0, 0, 0.5), SIZE), Block((x, 0, 1.5), SIZE)))
        step = x / 2  # upper blocks at step, 2 step, 3 step: their mean is 2 step = x
        upper = tuple(Block((k * step, 0, 0.5 + k), SIZE) for k in (1, 2, 3))
        out[f"stepped {f:+g}%"] = Scene((Block((0, 0, 0.5), SIZE), *upper))
    return out


def knife_table() -> list[dict[str, object]]:
    """Every backend on every knife edge: label and full-run / early-exit max displacement."""
    backends = {n: make_backend(n) for n in ("grid", *SIM_BACKENDS)}
    rows: list[dict[str, object]] = []
    for case, scene in knife_scenes().items():
        row: dict[str, object] = {"case": case, "expected_stable": "-" in case.split()[1]}
        for name, b in backends.items():
            full, fast = b.check_stability(scene, early_exit=False), b.check_stability(scene)
            row[name] = {"stable": full.stable, "early_stable": fast.stable,
                         "max_disp_m": round(full.max_displacement, 4), "early_steps": fast.steps}
        rows.append(row)
    for b in backends.values():
        b.close()
    return rows


def print_knife(rows: list[dict[str, object]]) -> None:
    names = ("grid", *SIM_BACKENDS)
    print("\n## knife edges (full run: stable / max displacement m; early-exit label)\n")
    lines = []
    for r in rows:
        cells = []
        for n in names:
            c = r[n]
            assert isinstance(c, dict)
            cells.append(f"{c['stable']} / {c['max_disp_m']} ({c['early_stable']})")
        lines.append([r["case"], r["expected_stable"], *cells])
    print(markdown_table(["case", "expected", *names], lines))


SPEED_COLUMNS = ("backend", "mode", "blocks", "towers", "towers_per_s", "towers_per_cpu_s",
                 "ms_per_tower", "stable_share")


def print_summary(s: dict) -> None:
    print(f"\n## {s['set']}\n")
    header = ["backend", "mode", "blocks", "towers", "towers/s", "towers/CPU-s", "ms/tower",
              "stable share"]
    print(markdown_table(header, [[r[k] for k in SPEED_COLUMNS] for r in s["speed"]]))
    print("\nlabel agreement (full runs):", s["pair_agreement"])
    print("early exit vs full run:", s["early_exit"])
    print("tau evidence:", s["tau_evidence"])
    d = s["disagreements"]
    print(f"towers with any label disagreement: {d['count']}; largest |support margin| among them: "
          f"{d['max_abs_margin_m']} m")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="about 8x fewer towers")
    ap.add_argument("--per-group", type=int, default=None,
                    help="2D towers per group (8 groups; default 40, quick 6); 3D get 2/5 of it")
    ap.add_argument("--knife-only", action="store_true", help="only the knife-edge table")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    set_threads(1)
    per2d = args.per_group or (6 if args.quick else 40)
    per3d = max(1, round(0.4 * per2d))
    t0 = time.perf_counter()
    knives = knife_table()
    print_knife(knives)
    if args.knife_only:
        return 0
    sets = [
        ("2D towers", towers("2D", ("Uni", "NonUni"), per2d, args.seed), ["grid", *SIM_BACKENDS]),
        ("3D towers", towers("3D", ("Uni",), per3d, args.seed), ["grid", "pybullet"]),
    ]
    summaries = []
    for label, scenes, names in sets:
        runs = bench_set(label, scenes, names)
        summary = summarize(label, runs, names)
        summary["towers"] = per_tower(scenes, runs, names)
        summary["disagreements"] = disagreements(summary["towers"])
        summaries.append(summary)
    for s in summaries:
        print_summary(s)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak resident memory: {peak_mb:.0f} MB; wall {time.perf_counter() - t0:.0f} s")
    report = {
        "benchmark": "stability", "seed": args.seed, "quick": args.quick,
        "towers_per_group": {"2D": per2d, "3D": per3d},
        "python": platform.python_version(), "machine": platform.machine(),
        "peak_rss_mb": round(peak_mb, 1), "knife_edges": knives, "sets": summaries,
    }
    atomic_write_text(args.out, json.dumps(report, indent=2))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
