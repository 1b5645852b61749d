"""The RL recipes' kit: seed sweeps of runs (cells of config and seed), reuse of finished runs,
the mean and spread over seeds, and the parts every RL recipe shares.

A recipe names its cells as labelled ``TrainConfig`` s and calls ``run_sweep(args, configs,
folder)``: the configs are cut to the fingerprint's budget under ``--fingerprint``
(``sweep_configs``), trained (or reused) over seeds ``0..--seeds-1`` with ``--workers``,
``--executor``, ``--reuse-only`` and the progress bars from its ``RecipeArgs``; the ``Sweep`` it
returns holds the configs as run (recorded in ``extra.cells``), the summaries, and the wall time
to report. ``write_sweep`` writes the table (``config``: scale, seeds, the recipe's own keys,
``args.marks()``). ``policy_sr(args, sweep)`` rolls each finished run's best and final
checkpoints on fresh episodes (``--policy-episodes``) for the tables' policy SR columns beside
the paper's best-epoch SR (``PolicySR``). ``Variant`` names a cell's agent, reward, HER, steps
and width as the tables do (``gdqn+dt+her``, ``gdqn+pl+w256+3x``); ``parse_cells`` reads
``--blocks`` / ``--variants``.

A finished run is reused only when its config equals the new one AND its recorded code is
unchanged (``goalrl.core.provenance.same_code`` rehashes the files it names); a run written
before runs recorded their code is trained again.
"""

from __future__ import annotations

import dataclasses
import json
import statistics
import time
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

from goalrl.agents.config import TrainConfig
from goalrl.agents.evaluate import DEFAULT_SEED, FINGERPRINT_EPISODES, evaluate_checkpoint
from goalrl.agents.trainer import train
from goalrl.core.paper import MLP_WIDTH, STACKING_BLOCKS
from goalrl.core.provenance import note_code, same_code
from goalrl.core.results import SR_COLUMNS, Row, write_results
from goalrl.core.threads import set_threads
from goalrl.envs.registry import reward_short
from goalrl.experiments.cells import run_cells
from goalrl.experiments.recipe_args import RecipeArgs

RUN_KEYS = ("success_rate", "overlap_ratio", "final_success_rate", "best_epoch", "wall_time_s",
            "cpu_time_s", "steps_per_s", "seed", "final_judged",
            "params_sha256")  # per-run results a sweep keeps
LAST_EPOCHS = 10  # "last-10 SR": the mean SR of a run's last test epochs
# a --fingerprint run (goalrl.core.fingerprint): 2 epochs of 2 collector batches of 4 envs,
# minibatches of 16 from the first step, an 8-step test epoch
FINGERPRINT_CUT: dict[str, Any] = {
    "steps": 64, "epochs": 2, "epoch_steps": None, "test_steps": 8, "n_envs": 4,
    "frames_per_batch": 16, "batch_size": 16, "updates_per_batch": 2, "buffer_size": 64,
    "learning_starts": 0, "device": "cpu", "logger": "none"}


def fingerprint_cut(cfg: TrainConfig) -> TrainConfig:
    """``cfg`` at the fingerprint's tiny budget (``FINGERPRINT_CUT``), on the CPU, no logger; its
    cell (env, blocks, agent, reward, HER, network, backend, judge, seed) kept."""
    return dataclasses.replace(cfg, **FINGERPRINT_CUT)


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
    final_success_rate_std: float = 0.0
    last_success_rate: float | None = None  # mean of the last LAST_EPOCHS test epochs
    last_success_rate_std: float | None = None

    def sr_metrics(self) -> tuple[dict[str, float | None], dict[str, float]]:
        """The ``SR_COLUMNS`` (best epoch, final epoch, last-10 mean) and their std over seeds
        (no spread with one seed)."""
        means = (self.success_rate, self.final_success_rate, self.last_success_rate)
        stds = (self.success_rate_std, self.final_success_rate_std, self.last_success_rate_std)
        spread = {k: v for k, v in zip(SR_COLUMNS, stds, strict=True)
                  if v is not None and len(self.runs) > 1}
        return dict(zip(SR_COLUMNS, means, strict=True)), spread


@dataclasses.dataclass(frozen=True)
class RunCell:
    """One training run of a sweep (a cell): its config (seed included) and run folder."""

    cfg: TrainConfig
    out: Path
    progress: bool = False
    fingerprint: bool = False  # a --fingerprint replay's run (``train(fingerprint=True)``)


def train_cell(cell: RunCell) -> dict[str, Any]:
    """Train one cell; its headline results (the keys ``summarize_seeds`` reads)."""
    return _headline(train(cell.cfg, cell.out, progress=cell.progress, fingerprint=cell.fingerprint))


def finished_cell(cell: RunCell) -> dict[str, Any] | None:
    """The headline results of the cell's finished run of the same config, else None."""
    res = cached_result(cell.cfg, cell.out)
    return None if res is None else _headline(res)


def _headline(res: dict[str, Any]) -> dict[str, Any]:
    """The run's RUN_KEYS, its last-10 SR, its per-epoch SR / OR history and its code record
    (``run_grid`` takes the code out: it goes into the recipe's provenance)."""
    history = res.get("history") or []
    last = [h["success_rate"] for h in history[-LAST_EPOCHS:]]
    return {**{k: res.get(k) for k in RUN_KEYS},
            "last_success_rate": statistics.fmean(last) if last else None,
            "success_rate_history": [h["success_rate"] for h in history],
            "overlap_ratio_history": [h.get("overlap_ratio") for h in history],
            "code": (res.get("provenance") or {}).get("code")}


def note_run_code(runs: Sequence[dict[str, Any] | None]) -> None:
    """Move each headline's code record into this process's provenance (cells in workers)."""
    for run in runs:
        if run is not None:
            note_code(run.pop("code", None))


def run_dir(root: Path, label: str, seed: int) -> Path:
    """``root/<label>/seed<S>`` with the label made a folder name."""
    return Path(root) / label.replace(" ", "_").replace("+", "-") / f"seed{seed}"


def run_grid(
    configs: dict[str, TrainConfig], seeds: Sequence[int], root: Path, *, workers: int = 1,
    executor: str = "local", progress: bool = True, reuse_only: bool = False,
    fingerprint: bool = False,
) -> dict[str, SeedSummary | None]:
    """Train every labelled config once per seed (``root/<label>/seed<S>``) as cells; aggregate.

    The cells run through ``goalrl.experiments.cells.run_cells`` (``workers`` processes or Ray
    tasks, same results either way); finished runs with the same config are reused.
    ``reuse_only`` trains nothing: a label with an unfinished seed maps to None.
    ``fingerprint`` (configs already ``fingerprint_cut``) trains every cell, reusing nothing.
    """
    progress = progress and workers == 1 and executor == "local"  # one bar at a time
    grid = {label: [RunCell(dataclasses.replace(cfg, seed=s), run_dir(root, label, s), progress,
                            fingerprint) for s in seeds] for label, cfg in configs.items()}
    cells = [c for row in grid.values() for c in row]
    results = [finished_cell(c) for c in cells] if reuse_only and not fingerprint else run_cells(
        train_cell, cells, workers=workers, executor=executor,
        finished=None if fingerprint else finished_cell)
    note_run_code(results)
    out: dict[str, SeedSummary | None] = {}
    it = iter(results)
    for label, row in grid.items():
        runs = [r for r in (next(it) for _ in row) if r is not None]
        out[label] = summarize_seeds(label, runs) if len(runs) == len(row) else None
    return out


def cached_result(cfg: TrainConfig, out: Path) -> dict[str, Any] | None:
    """A finished run's results.json when its config equals ``cfg`` and the code it recorded is
    unchanged (so sweeps can resume); None otherwise, and for a run that recorded no code."""
    path = out / "results.json"
    if not path.is_file():
        return None
    res = json.loads(path.read_text())
    if not same_code((res.get("provenance") or {}).get("code")):
        return None
    old, now = res.get("config") or {}, cfg.resolved().to_dict()
    # a field added since the run finished matches when the new config keeps its default
    defaults = {f.name: f.default for f in dataclasses.fields(TrainConfig)}
    now = {k: v for k, v in now.items() if k in old or v != defaults.get(k, dataclasses.MISSING)}
    return res if old == now else None


def fingerprint_runs(summaries: dict[str, SeedSummary | None]) -> dict[str, Any]:
    """A --fingerprint results file's ``extra`` for a recipe whose rows show no run: every
    finished label's per-seed headlines (SR / OR histories, final weights' sha256)."""
    return {"runs": {label: s.runs for label, s in summaries.items() if s is not None}}


def summarize_run(label: str, res: dict[str, Any]) -> SeedSummary:
    """One run's results.json as a one-seed summary (no spread)."""
    return summarize_seeds(label, [_headline(res)])


def summarize_seeds(label: str, runs: list[dict[str, Any]]) -> SeedSummary:
    """Aggregate per-seed result dicts (keys as in results.json)."""
    sr = [r["success_rate"] for r in runs]
    ors = [r["overlap_ratio"] for r in runs if r["overlap_ratio"] is not None]
    last = [r["last_success_rate"] for r in runs if r.get("last_success_rate") is not None]
    final = [r["final_success_rate"] for r in runs]
    return SeedSummary(
        label=label,
        success_rate=statistics.fmean(sr),
        success_rate_std=statistics.pstdev(sr),
        overlap_ratio=statistics.fmean(ors) if ors else None,
        overlap_ratio_std=statistics.pstdev(ors) if ors else None,
        final_success_rate=statistics.fmean(final),
        wall_time_s=sum(r["wall_time_s"] for r in runs),
        runs=runs,
        final_success_rate_std=statistics.pstdev(final),
        last_success_rate=statistics.fmean(last) if len(last) == len(runs) else None,
        last_success_rate_std=statistics.pstdev(last) if len(last) == len(runs) else None,
    )


# ----------------------------------------------------------------- the recipes' sweeps
WALL_TIME_NOTE = ("Wall time: the runs' summed training wall time (also of runs reused from an "
                  "earlier call, and under --reuse-only) plus this call's time outside training.")


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A recipe's seed sweep after ``run_sweep``: per label its config as run (fingerprint-cut
    under ``--fingerprint``) and its summary (None: a seed has not finished)."""

    configs: dict[str, TrainConfig]
    seeds: list[int]
    root: Path
    """the runs folder: ``root/<label>/seed<S>``"""
    summaries: dict[str, SeedSummary | None]
    started: float
    """``time.perf_counter()`` when the sweep began"""
    sweep_s: float
    """wall time of the sweep itself in this call (training, or looking up finished runs)"""
    fingerprint: bool = False

    def cell(self, label: str) -> dict[str, Any]:
        """What ``extra.cells`` records of a finished label: its resolved config and its runs."""
        summary = self.summaries[label]
        assert summary is not None, f"{label} has not finished"
        return {"config": self.configs[label].resolved().to_dict(), "runs": summary.runs}

    def run_dirs(self, label: str) -> list[Path]:
        """The run folder of each seed of ``label``."""
        return [run_dir(self.root, label, s) for s in self.seeds]

    def missing(self) -> list[str]:
        """The labels with an unfinished seed, in sweep order."""
        return [label for label, s in self.summaries.items() if s is None]

    def wall_time_s(self) -> float:
        """What the table reports (``WALL_TIME_NOTE``): the finished runs' summed wall time plus
        this call's time since the sweep began, less the sweep's own (evaluation, tables)."""
        runs = sum(s.wall_time_s for s in self.summaries.values() if s is not None)
        return runs + max(0.0, time.perf_counter() - self.started - self.sweep_s)

    def fingerprint_extra(self) -> dict[str, Any] | None:
        """``fingerprint_runs`` for a ``--fingerprint`` replay of a recipe whose rows show no
        run; None otherwise."""
        return fingerprint_runs(self.summaries) if self.fingerprint else None


def sweep_configs(args: RecipeArgs, configs: Mapping[str, TrainConfig]) -> dict[str, TrainConfig]:
    """``configs`` as a sweep runs them: ``fingerprint_cut`` under ``--fingerprint``."""
    return {label: fingerprint_cut(cfg) if args.fingerprint else cfg for label, cfg in configs.items()}


def run_sweep(args: RecipeArgs, configs: Mapping[str, TrainConfig], root: Path) -> Sweep:
    """``run_grid`` of ``sweep_configs(args, configs)`` over seeds ``0..args.seeds-1`` in
    ``root``, with the recipe's workers, executor, progress bars, ``--reuse-only`` and
    ``--fingerprint``; this process keeps one torch thread (``set_threads(1)``: the cells run
    side by side, and the recipe's evaluations after them)."""
    set_threads(1)
    cut, seeds, start = sweep_configs(args, configs), list(range(args.seeds)), time.perf_counter()
    summaries = run_grid(cut, seeds, root, workers=args.workers, executor=args.executor,
                         progress=args.progress, reuse_only=args.reuse_only,
                         fingerprint=args.fingerprint)
    return Sweep(cut, seeds, Path(root), summaries, start, time.perf_counter() - start,
                 args.fingerprint)


def missing_note(missing: Sequence[str]) -> str:
    """The notes' sentence naming the cells not in the table ('' when every cell is)."""
    return f" Not run yet (no finished runs for all seeds): {', '.join(missing)}." if missing else ""


def write_sweep(args: RecipeArgs, sweep: Sweep, name: str, rows: Sequence[Row], *, title: str,
                notes: str, config: Mapping[str, Any] | None = None,
                extra: dict[str, Any] | None = None) -> None:
    """``write_results`` of a sweep's table into ``args.results``: ``config`` is the scale, the
    seeds, the recipe's own ``config`` and ``args.marks()``; the wall time ``sweep.wall_time_s``;
    ``notes`` followed by ``WALL_TIME_NOTE`` and ``missing_note``; ``extra`` by default
    ``sweep.fingerprint_extra()`` (for a table whose rows show no run)."""
    write_results(name, rows, title=title, out_dir=args.results,
                  config={"scale": args.scale, "seeds": sweep.seeds, **(config or {}), **args.marks()},
                  wall_time_s=sweep.wall_time_s(),
                  notes=f"{notes} {WALL_TIME_NOTE}{missing_note(sweep.missing())}",
                  extra=sweep.fingerprint_extra() if extra is None else extra)


def stacking_row(label: str, s: SeedSummary, paper: dict[str, float | None] | None = None,
                 policy: Columns | None = None) -> Row:
    """A stacking cell's SR columns, its ``policy`` SR columns (``PolicySR.columns``; none when
    None) and OR, mean ± std over seeds (no spread with one seed), beside ``paper``."""
    sr, spread = s.sr_metrics()
    ours, more = policy or ({}, {})
    spread = {**spread, **more}
    if len(s.runs) > 1:
        spread = {**spread, "OR": s.overlap_ratio_std or 0.0}
    return Row(label, {**sr, **ours, "OR": s.overlap_ratio}, paper or {}, spread)


# ----------------------------------------------------------------- the policy SR
# greedy episodes per checkpoint for the policy SR columns (FINGERPRINT_EPISODES under --fingerprint)
POLICY_EPISODES = {"smoke": 100, "default": 1_000, "paper": 1_000}
POLICY_COLUMNS = {"best": "policy SR (best ckpt)", "final": "policy SR (final ckpt)"}
Columns = tuple[dict[str, float | None], dict[str, float]]  # a row's values and their spread


def policy_episodes(args: RecipeArgs) -> int:
    """Greedy episodes per checkpoint for the policy SR columns: 0 (off) under
    ``--policy-episodes 0``, ``FINGERPRINT_EPISODES`` under ``--fingerprint``, else the flag's
    value or the scale's (``POLICY_EPISODES``)."""
    n = args.options.get("policy_episodes")
    if n == 0:
        return 0
    if args.fingerprint:
        return FINGERPRINT_EPISODES
    return n or POLICY_EPISODES.get(args.scale, POLICY_EPISODES["paper"])


def evaluate_run(run: Path, episodes: int) -> dict[str, dict[str, Any]]:
    """Per checkpoint of ``run`` (best, final): its SR over ``episodes`` fresh episodes, each run
    to its end, a time-out a failure (``evaluate_checkpoint``, seed ``DEFAULT_SEED``), with the
    binomial standard error and the outcome counts."""
    out = {}
    for which in POLICY_COLUMNS:
        ev = evaluate_checkpoint(run, which=which, episodes=episodes)
        out[which] = {"success_rate": ev.success_rate, "se": ev.standard_error,
                      "counts": ev.counts()}
    return out


@dataclasses.dataclass(frozen=True)
class PolicySR:
    """The policy SR of a table's runs: per label, each seed's ``evaluate_run`` (with its
    training ``seed``); no label when the columns are off."""

    episodes: int
    runs: dict[str, list[dict[str, Any]]]

    def columns(self, label: str) -> Columns:
        """The label's policy SR columns, the mean over its runs, with their spread: the std over
        runs, or the binomial SE of a single run; nothing for a label without runs."""
        evals = self.runs.get(label) or []
        if not evals:
            return {}, {}
        ours: dict[str, float | None] = {}
        spread: dict[str, float] = {}
        for which, column in POLICY_COLUMNS.items():
            rates = [e[which]["success_rate"] for e in evals]
            ours[column] = statistics.fmean(rates)
            spread[column] = statistics.pstdev(rates) if len(rates) > 1 else evals[0][which]["se"]
        return ours, spread

    def extra(self) -> dict[str, Any]:
        """The results file's ``extra.policy_sr`` (every run's rates, SE and outcome counts);
        nothing when off."""
        if not self.runs:
            return {}
        return {"policy_sr": {"episodes": self.episodes, "episode_seed": DEFAULT_SEED,
                              "runs": self.runs}}

    def note(self, limit: str) -> str:
        """The notes' sentences on the policy SR columns ('' when off); ``limit`` says how the
        env's episodes end (its time limit)."""
        if not self.runs:
            return ""
        se = max(e[w]["se"] for evals in self.runs.values() for e in evals for w in POLICY_COLUMNS)
        return (f" Policy SR (ours): the best test epoch's checkpoint (the one the paper reports) "
                f"and the final one, each rolled greedily on {self.episodes} fresh episodes (seed "
                f"{DEFAULT_SEED}), every episode run to its end ({limit}) and a time-out counted "
                "as a failure; the paper's best-epoch SR is instead the highest of a run's ~100 "
                "short test epochs, each counting only the episodes that finish inside it, so it "
                "picks the luckiest epoch, where the policy SR measures what the reported "
                "checkpoint does. Each run's binomial standard error sqrt(p (1 - p) / n) is at "
                f"most {se:.3f} here (each run's rate, SE and outcomes: extra.policy_sr); ± std "
                "over seeds, ± that SE for a single run.")


def policy_sr(args: RecipeArgs, sweep: Sweep) -> PolicySR:
    """``evaluate_run`` of every seed of each finished label of ``sweep`` with
    ``policy_episodes(args)`` episodes (nothing under ``--policy-episodes 0``)."""
    n = policy_episodes(args)
    done = [label for label, s in sweep.summaries.items() if s is not None] if n else []
    return PolicySR(n, {label: [{"seed": seed, **evaluate_run(run, n)} for seed, run in
                                zip(sweep.seeds, sweep.run_dirs(label), strict=True)]
                        for label in done})


def ceiling_row(blocks: int) -> Row:
    """The best SR any goal-free policy can reach on the stacking pool of ``blocks`` blocks
    (exhaustive: ``goalrl.envs.ceiling``), the first row of a stacking table's block count."""
    from goalrl.envs.ceiling import goal_free_ceiling
    from goalrl.envs.targets import target_pool

    return Row(f"{blocks} blocks goal-free ceiling", {"SR": goal_free_ceiling(target_pool(blocks))})


# ----------------------------------------------------------------- the cells' names
@dataclasses.dataclass(frozen=True)
class Variant:
    """A table's variant of a run: agent, reward, hindsight goals, training steps as a multiple
    of the scale's, and the Q network's hidden width."""

    agent: str
    reward: str = "sparse"
    her: bool = False
    times: int = 1
    hidden: int = MLP_WIDTH

    @property
    def name(self) -> str:
        """``gdqn+pl``, ``gdqn+dt+her``, ``gdqn+pl+w256+3x``: the agent, the reward's short name
        (``goalrl.envs.registry.reward_short``; none for sparse), ``+her``, ``+w<hidden>`` off
        the paper's width and ``+<times>x`` off one."""
        parts = (self.agent, reward_short(self.reward).lower(), "her" if self.her else "",
                 f"w{self.hidden}" if self.hidden != MLP_WIDTH else "",
                 f"{self.times}x" if self.times != 1 else "")
        return "+".join(p for p in parts if p)


def variants(*cells: Variant) -> dict[str, Variant]:
    """The variants by name, in order."""
    return {v.name: v for v in cells}


def parse_cells(args: RecipeArgs, known: Collection[str], recipe: str) -> tuple[list[int], list[str]]:
    """``--blocks`` and ``--variants`` (comma-separated) as lists; SystemExit with one line naming
    the unknown variants and the block counts the paper's tables do not have."""
    blocks, names = [int(b) for b in args.blocks.split(",")], args.variants.split(",")
    bad = sorted(set(names) - set(known)) + [str(b) for b in dict.fromkeys(blocks)
                                             if b not in STACKING_BLOCKS]
    if bad:
        raise SystemExit(f"{recipe}: error: unknown variant or block count: {', '.join(bad)}")
    return blocks, names
