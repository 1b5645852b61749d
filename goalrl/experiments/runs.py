"""Run one config over several seeds and aggregate, for the recipes (mean and spread over seeds)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from goalrl.agents.config import TrainConfig
from goalrl.agents.trainer import run_title, train

SCALES = ("smoke", "default", "paper")


@dataclasses.dataclass
class SeedSummary:
    """Mean and population std over seeds of a run's headline metrics."""

    label: str
    success_rate: float
    success_rate_std: float
    overlap_ratio: float | None
    overlap_ratio_std: float | None
    final_success_rate: float
    wall_time_s: float
    runs: list[dict[str, Any]]


def run_seeds(
    cfg: TrainConfig, seeds: Sequence[int], root: Path, *, label: str | None = None,
    progress: bool = True, reuse_only: bool = False,
) -> SeedSummary | None:
    """Train ``cfg`` once per seed under ``root/<label>/seed<S>``; aggregate the results.

    Finished runs with the same config are reused; ``reuse_only`` trains nothing and returns None
    when some seed has no finished run.
    """
    label = label or run_title(cfg)
    runs = []
    for seed in seeds:
        out = root / label.replace(" ", "_").replace("+", "-") / f"seed{seed}"
        run_cfg = dataclasses.replace(cfg, seed=seed)
        res = cached_result(run_cfg, out)
        if res is None and reuse_only:
            return None
        res = res or train(run_cfg, out, progress=progress)
        keys = ("success_rate", "overlap_ratio", "final_success_rate", "best_epoch",
                "wall_time_s", "cpu_time_s", "steps_per_s", "seed")
        runs.append({k: res.get(k) for k in keys})
    return summarize_seeds(label, runs)


def cached_result(cfg: TrainConfig, out: Path) -> dict[str, Any] | None:
    """A finished run's results.json when its config equals ``cfg`` (so sweeps can resume)."""
    path = out / "results.json"
    if not path.is_file():
        return None
    res = json.loads(path.read_text())
    return res if res.get("config") == cfg.resolved().to_dict() else None


def summarize_seeds(label: str, runs: list[dict[str, Any]]) -> SeedSummary:
    """Aggregate per-seed result dicts (keys as in results.json)."""
    sr = [r["success_rate"] for r in runs]
    ors = [r["overlap_ratio"] for r in runs if r["overlap_ratio"] is not None]
    return SeedSummary(
        label=label,
        success_rate=statistics.fmean(sr),
        success_rate_std=statistics.pstdev(sr),
        overlap_ratio=statistics.fmean(ors) if ors else None,
        overlap_ratio_std=statistics.pstdev(ors) if ors else None,
        final_success_rate=statistics.fmean(r["final_success_rate"] for r in runs),
        wall_time_s=sum(r["wall_time_s"] for r in runs),
        runs=runs,
    )


def recipe_parser(description: str) -> argparse.ArgumentParser:
    """The shared command line of the RL recipes."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--scale", choices=SCALES, default="default",
                   help="smoke (seconds), default (a fraction of the paper's steps), paper")
    p.add_argument("--seeds", type=int, default=3, help="seeds per cell (>= 3 for a spread)")
    p.add_argument("--runs", default="runs", help="folder for the per-run outputs")
    p.add_argument("--results", default="results", help="folder for <name>.json / .md")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--reuse-only", action="store_true",
                   help="train nothing: tabulate the cells whose runs have all finished")
    return p
