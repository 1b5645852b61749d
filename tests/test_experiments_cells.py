"""The cell runner: a local pool and Ray give the in-process results in cell order; finished cells are
reused; every recipe's --help lists the shared flags."""

from __future__ import annotations

import contextlib
import io
import json
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from goalrl.agents.config import TrainConfig
from goalrl.experiments.cells import run_cells
from goalrl.experiments.runs import RunCell, finished_cell, run_grid, train_cell

TESTS = Path(__file__).resolve().parent
RECIPES = sorted(p.stem for p in (TESTS.parent / "recipes").glob("*.py"))
TINY = TrainConfig(env="navigation", size=5, agent="gdqn", steps=300, epochs=3, test_steps=40,
                   n_envs=8, frames_per_batch=32)


@dataclass(frozen=True)
class Draw:
    """A trivial cell: a seeded draw, written to ``out`` (so a finished one can be found)."""

    seed: int
    out: Path


def draw(cell: Draw) -> list[float]:
    values = np.random.default_rng(cell.seed).normal(size=3).round(12).tolist()
    cell.out.write_text(json.dumps({"values": values, "pid": os.getpid()}))
    return values


def finished_draw(cell: Draw) -> list[float] | None:
    return json.loads(cell.out.read_text())["values"] if cell.out.is_file() else None


def _draws(root: Path, seeds: list[int]) -> list[Draw]:
    root.mkdir(parents=True, exist_ok=True)
    return [Draw(s, root / f"{s}.json") for s in seeds]


def _curves(root: Path) -> list[list[dict]]:
    """Every run's per-epoch history (no timings), in folder order."""
    drop = {"epoch_wall_s"}
    return [[{k: v for k, v in epoch.items() if k not in drop} for epoch in
             json.loads(p.read_text())["history"]] for p in sorted(root.rglob("results.json"))]


def test_pool_of_two_gives_the_in_process_results(tmp_path: Path) -> None:
    configs = {"gdqn 5x5": TINY}
    alone = run_grid(configs, [0, 1], tmp_path / "alone", workers=1, progress=False)["gdqn 5x5"]
    pooled = run_grid(configs, [0, 1], tmp_path / "pool", workers=2, progress=False)["gdqn 5x5"]
    assert alone is not None and pooled is not None
    assert [r["seed"] for r in pooled.runs] == [0, 1]  # cell order, not completion order
    assert [(r["success_rate"], r["final_success_rate"]) for r in pooled.runs] == [
        (r["success_rate"], r["final_success_rate"]) for r in alone.runs]
    assert _curves(tmp_path / "alone") == _curves(tmp_path / "pool")
    assert len(_curves(tmp_path / "pool")) == 2


def test_pool_runs_cells_in_workers_and_keeps_order(tmp_path: Path) -> None:
    seeds = [5, 3, 8, 1, 2]
    alone = run_cells(draw, _draws(tmp_path / "a", seeds))
    pooled = run_cells(draw, _draws(tmp_path / "b", seeds), workers=2)
    assert pooled == alone == [draw(Draw(s, tmp_path / "x.json")) for s in seeds]
    pids = {json.loads(c.out.read_text())["pid"] for c in _draws(tmp_path / "b", seeds)}
    assert os.getpid() not in pids


def test_finished_cells_are_reused_not_recomputed(tmp_path: Path) -> None:
    cells = _draws(tmp_path, [0, 1, 2])
    first = run_cells(draw, cells[:2], finished=finished_draw)
    stamps = {c.seed: c.out.stat().st_mtime_ns for c in cells[:2]}
    cells[0].out.write_text(json.dumps({"values": [7.0], "pid": 0}))  # a "finished" marker
    again = run_cells(draw, cells, finished=finished_draw, workers=2)
    assert again == [[7.0], first[1], draw(Draw(2, tmp_path / "y.json"))]
    assert cells[1].out.stat().st_mtime_ns == stamps[1]  # not rerun


def test_finished_rl_run_is_reused(tmp_path: Path) -> None:
    cell = RunCell(TINY, tmp_path / "run")
    assert finished_cell(cell) is None
    trained = train_cell(cell)
    stamp = (cell.out / "results.json").stat().st_mtime_ns
    assert run_cells(train_cell, [cell], finished=finished_cell) == [trained]
    assert (cell.out / "results.json").stat().st_mtime_ns == stamp
    other = RunCell(replace(TINY, lr=2e-3), cell.out)
    assert finished_cell(other) is None  # another config is not a finished run of this one


def test_ray_gives_the_in_process_results(tmp_path: Path, monkeypatch) -> None:
    pytest.importorskip("ray")
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    # Ray workers import this module by name: put its folder on their path.
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    seeds = [4, 0, 9]
    alone = run_cells(draw, _draws(tmp_path / "a", seeds))
    assert run_cells(draw, _draws(tmp_path / "r", seeds), workers=2, executor="ray") == alone


def test_unknown_executor_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown executor 'dask'; choose local or ray"):
        run_cells(draw, _draws(tmp_path, [0]), executor="dask")


@pytest.mark.parametrize("name", RECIPES)
def test_every_recipe_help_lists_the_shared_flags(name: str, load_recipe) -> None:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as exit_:
        load_recipe(name).main(["--help"])
    assert exit_.value.code == 0
    for flag in ("--scale", "--runs DIR", "--results DIR", "--executor", "--workers N",
                 "--no-progress"):
        assert flag in out.getvalue(), (name, flag)
    assert "--out-dir" not in out.getvalue() and "--runs-root" not in out.getvalue()
