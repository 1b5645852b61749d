"""Recipe: trained GDQN target-stacking policies judged by grid, pymunk, pybullet and mujoco envs and
carried out by Baxter (pybullet, full physics); success rates side by side, gaps explained.

For 2, 3 and 4 blocks, one policy per block count (``--run-N``, else trained here and reused
when finished; by default GDQN+PL, our placement reward, the best variant of
results/target_stacking.md; ``--reward`` picks another) is rolled greedily: K episodes per env
backend (same seed, so the same targets and spawns), then E episodes one at a time (pybullet
env, N = 1) whose moves Baxter executes on a 3 cm grid with a 2 mm side gap between neighbours
(``goalrl.robot.stacking.SIDE_GAP``); the robot's success = the env episode built the target AND
Baxter's blocks ended within tau of it AND stood 2 s of physics. The paper has no robot numbers
for target stacking and no placement reward, so its column is '-'. One episode per block count
(a 4-block build among them) goes to ``--record`` (rerun: block poses, joint angles, camera
frames; ``goalrl replay`` reads it back). The training-run row carries the policy SR
(``--policy-episodes``, on by default): the run's best and final checkpoints rolled greedily on
1000 fresh episodes of its own env, every one to its end, a time-out a failure.

    python recipes/baxter_target_stacking.py --scale default [--reward placement] [--blocks 2,3,4]
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import shutil
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from goalrl.agents.config import TrainConfig
from goalrl.agents.policy import load_policy
from goalrl.agents.trainer import params_sha256
from goalrl.core.paper import STACKING_BLOCKS, gdqn_sr
from goalrl.core.results import Row, write_results
from goalrl.core.threads import set_threads
from goalrl.envs import make_env
from goalrl.envs.registry import REWARDS
from goalrl.envs.rollouts import Policy, first_outcomes
from goalrl.experiments.cells import run_cells
from goalrl.experiments.parser import add_policy_flag, recipe_parser
from goalrl.experiments.recipe_args import RecipeArgs, parse_recipe
from goalrl.experiments.runs import (
    PolicySR,
    RunCell,
    Variant,
    evaluate_run,
    fingerprint_cut,
    finished_cell,
    note_run_code,
    policy_episodes,
    summarize_run,
    train_cell,
)
from goalrl.robot.episode import RobotEpisode, first_disturbance, run_robot_episode
from goalrl.robot.recording import read_robot_recording, record_robot

NAME = "baxter_target_stacking"
# the engines that judge the same env episodes (--backends; grid first: the others are counted
# against it); before mujoco joined (2026-12-22) the first three (goalrl.core.replay)
BACKENDS = ("grid", "pymunk", "pybullet", "mujoco")
# scale -> (training steps per block count, env episodes per backend, Baxter episodes)
SCALES: dict[str, tuple[dict[int, int], int, int]] = {
    "smoke": ({2: 1_000, 3: 1_000, 4: 1_000}, 8, 1),
    "default": ({2: 200_000, 3: 300_000, 4: 1_000_000}, 100, 40),
}
FRAME_EVERY = 4  # executed steps between camera frames
# --fingerprint (goalrl.core.fingerprint): every block count's policy trained afresh at the kit's
# tiny budget (goalrl.experiments.runs.fingerprint_cut) under <runs>/fingerprint (--run-N
# ignored), then this many env episodes per backend and Baxter episodes per block count, with no
# camera frames (no behaviour: each costs a render)
FINGERPRINT_EPISODES, FINGERPRINT_ROBOT_EPISODES = 4, 1
FINGERPRINT_FOLDER = "fingerprint"
# how the policy SR's episodes end (goalrl.agents.evaluate: the env the run trained on)
POLICY_LIMIT = "the env's own time limit of n_blocks x (H + W) steps, on the backend the run trained on"


def config_for(scale: str, blocks: int, seed: int, reward: str = "placement",
               fingerprint: bool = False) -> TrainConfig:
    """The GDQN run (with ``reward``) used when no ``--run-N`` is given (``fingerprint``: at the
    fingerprint's tiny budget)."""
    cfg = TrainConfig(env="stacking", blocks=blocks, agent="gdqn", reward=reward,
                      steps=SCALES[scale][0][blocks], seed=seed)
    if fingerprint:
        return fingerprint_cut(cfg)
    if scale == "smoke":
        return replace(cfg, epochs=5, test_steps=100, n_envs=8, frames_per_batch=32)
    return cfg


def given_runs(args: RecipeArgs, blocks: Sequence[int]) -> dict[int, Path]:
    """The run folders given with ``--run-N`` (none under ``--fingerprint``)."""
    if args.fingerprint:
        return {}
    return {n: Path(getattr(args, f"run_{n}")) for n in blocks if getattr(args, f"run_{n}")}


def policy_runs(args: RecipeArgs, blocks: Sequence[int]) -> dict[int, Path]:
    """The run folder of each block count's policy: given (``--run-N``), finished, or trained
    now (the missing ones as cells: ``--workers`` processes or ``--executor ray`` tasks).
    ``--fingerprint``: all of them trained now, none given or reused."""
    fp, given = args.fingerprint, given_runs(args, blocks)
    cells = {n: RunCell(config_for(args.scale, n, args.seed, args.reward, fp),
                        _run_folder(args, n), fingerprint=fp)
             for n in blocks if n not in given}
    for cell in cells.values():
        if finished_cell(cell) is None:
            print(f"training {cell.cfg.blocks}-block {variant(args.reward)} ({cell.cfg.steps} "
                  f"steps) -> {cell.out}")
    note_run_code(run_cells(train_cell, list(cells.values()), workers=args.workers,
                            executor=args.executor, finished=None if fp else finished_cell))
    return {n: given[n] if n in given else cells[n].out for n in blocks}


def variant(reward: str) -> str:
    """``GDQN+PL`` for the placement reward, ``GDQN`` for sparse, and so on."""
    return Variant("gdqn", reward).name.upper()


def _run_folder(args: RecipeArgs, blocks: int) -> Path:
    sub = variant(args.reward).lower().replace("+", "_") + f"_{blocks}b"
    if args.fingerprint:
        return args.runs / FINGERPRINT_FOLDER / args.scale / sub
    return args.runs / sub if args.scale == "default" else args.runs / args.scale / sub


def env_rates(policy: Policy, blocks: int, episodes: int, seed: int,
              backends: Sequence[str] = BACKENDS) -> dict[str, list[str]]:
    """Outcome of each of ``episodes`` first episodes per backend (same seed: same episodes)."""
    out = {}
    for backend in backends:
        env = make_env("stacking", n_blocks=blocks, backend=backend, batch_size=[episodes], seed=seed)
        out[backend] = first_outcomes(policy, env)
        env.close()
    return out


def parse_backends(parser: Any, text: str) -> tuple[str, ...]:
    """``--backends``: known engine names, grid first (the others are counted against it)."""
    names = tuple(t.strip() for t in text.split(",") if t.strip())
    unknown = [n for n in names if n not in BACKENDS]
    if unknown or not names or names[0] != "grid" or len(set(names)) < len(names):
        parser.error(f"--backends takes {', '.join(BACKENDS)} (comma-separated, grid first, each "
                     f"once), got {text!r}")
    return names


def robot_runs(policy: Policy, blocks: int, episodes: int, seed: int,
               frame_every: int | None = FRAME_EVERY) -> list[RobotEpisode]:
    """``episodes`` single episodes (pybullet env, seeds seed, seed + 1, ...) executed by Baxter
    (a camera frame every ``frame_every`` executed steps; None: none)."""
    runs = []
    for k in range(episodes):
        env = make_env("stacking", n_blocks=blocks, backend="pybullet", batch_size=[1], seed=seed + k)
        ep = run_robot_episode(policy, env, frame_every=frame_every)
        env.close()
        err = 1e3 * ep.errors.max() if ep.errors.size else float("nan")
        print(f"  baxter {blocks}b #{k}: {ep.rollout.target} env {ep.rollout.outcome}, built "
              f"{ep.robot_built}, standing {ep.standing}, max error {err:.2f} mm")
        runs.append(ep)
    return runs


def rate(flags: Sequence[bool]) -> tuple[float, float]:
    """Success rate and its binomial standard error."""
    p = sum(flags) / len(flags) if flags else 0.0
    return p, math.sqrt(p * (1 - p) / len(flags)) if flags else 0.0


def training_row(blocks: int, run: Path, policy: PolicySR | None = None) -> Row | None:
    """The policy's own training run: best-epoch SR (the paper's metric), final and last-10 SR
    (one seed: no spread) and the ``policy`` SR columns of its label ``str(blocks)`` (± binomial
    SE); None for a run folder without results.json."""
    path = run / "results.json"
    if not path.is_file():
        return None
    res = json.loads(path.read_text())
    ours, spread = summarize_run(str(run), res).sr_metrics()
    more, more_spread = policy.columns(str(blocks)) if policy else ({}, {})
    return Row(f"{blocks} blocks, the policy's training run ({len(res['history'])} test epochs)",
               {**ours, **more}, {"SR": None}, {**spread, **more_spread})


def run_policy_sr(args: RecipeArgs, runs: dict[int, str]) -> PolicySR:
    """The policy SR of each block count's run that has results.json (``policy_episodes``
    episodes per checkpoint; none under ``--policy-episodes 0``)."""
    n = policy_episodes(args)
    done = [b for b, run in runs.items() if n and (Path(run) / "results.json").is_file()]
    return PolicySR(n, {str(b): [evaluate_run(Path(runs[b]), n)] for b in done})


def rows_for(blocks: int, outcomes: dict[str, list[str]], robot: list[RobotEpisode]) -> list[Row]:
    """SR per env backend, on Baxter's episodes in the env, and executed by Baxter (the paper has
    no number for any of them: '-')."""
    paper: dict[str, float | None] = {"SR": None}
    rows = []
    for backend, outs in outcomes.items():
        sr, se = rate([o == "success" for o in outs])
        rows.append(Row(f"{blocks} blocks, {backend} env ({len(outs)} ep.)", {"SR": sr}, paper,
                        {"SR": se}))
    sr, se = rate([ep.rollout.success for ep in robot])
    rows.append(Row(f"{blocks} blocks, pybullet env, Baxter's {len(robot)} ep.", {"SR": sr}, paper,
                    {"SR": se}))
    sr, se = rate([ep.success for ep in robot])
    rows.append(Row(f"{blocks} blocks, Baxter-executed ({len(robot)} ep.)", {"SR": sr}, paper,
                    {"SR": se}))
    return rows


def summary(outcomes: dict[str, list[str]], robot: list[RobotEpisode], seed: int) -> dict[str, Any]:
    """Outcome counts, backend disagreements with grid, and the robot's per-episode record
    (episode k was seeded ``seed + k``)."""
    differ = {b: sum(g != o for g, o in zip(outcomes["grid"], outs, strict=True))
              for b, outs in outcomes.items() if b != "grid"}
    eps = [{"target": ep.rollout.target, "env": ep.rollout.outcome, "built": ep.robot_built,
            "standing": ep.standing, "errors_mm": [round(1e3 * e, 3) for e in ep.errors],
            "settle_mm": [round(1e3 * e, 3) for e in ep.settle], "seed": seed + k,
            "disturbance": _asdict(first_disturbance(ep))} for k, ep in enumerate(robot)]
    lost = [_lost(ep, seed + k) for k, ep in enumerate(robot) if ep.rollout.success and not ep.success]
    return {"outcomes": {b: dict(Counter(o)) for b, o in outcomes.items()},
            "episodes_differing_from_grid": differ, "robot_episodes": eps,
            "env_successes_lost_by_robot": lost}


def fingerprint_extra(policy: Any, run: Path, outcomes: dict[str, list[str]],
                      robot: list[RobotEpisode]) -> dict[str, Any]:
    """A --fingerprint replay's sensitive outputs of one block count: the rolled (best) and the
    final policy's parameter sha256, every env episode's outcome per backend, and per Baxter
    episode its actions and a sha256 of the poses and joints it logged."""
    final = json.loads((run / "results.json").read_text()).get("params_sha256")
    return {"best_params_sha256": params_sha256(policy), "final_params_sha256": final,
            "env_outcomes": outcomes,
            "robot": [{"actions": list(ep.rollout.actions), "logs_sha256": _logs_sha(ep)}
                      for ep in robot]}


def _logs_sha(ep: RobotEpisode) -> str:
    h = hashlib.sha256()
    for log in ep.logs:
        for part in (log.ee, log.centers, log.quaternions, list(log.joints.values())):
            h.update(np.asarray(part, dtype=np.float64).tobytes())
    return h.hexdigest()


def _asdict(d: Any) -> dict[str, Any] | None:
    return dataclasses.asdict(d) if d is not None else None


def _lost(ep: RobotEpisode, seed: int) -> str:
    """Why Baxter failed an episode the env counts as a success, in words."""
    d = first_disturbance(ep)
    where = "the 2 s physics check" if d is None or d.event == "checked" else \
        f"{d.event} of block {d.handled_block} to cell {d.cell}"
    moved = f"block {d.moved_block} moved {1e3 * d.displacement:.2f} mm" if d else \
        f"max error {1e3 * ep.errors.max():.2f} mm"
    return f"{ep.rollout.target} (seed {seed}): {moved} during {where}"


def record(path: Path, robot: dict[int, list[RobotEpisode]]) -> None:
    """One episode per block count (a robot success first, else any executed one) to ``path``."""
    chosen = [next((e for e in eps if e.success), next((e for e in eps if e.execution), None))
              for eps in robot.values()]
    picked = [e for e in chosen if e is not None and e.execution is not None]
    if not picked:
        print("nothing executed: no recording written")
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    title = "; ".join(f"{len(e.plans)} blocks, target {e.rollout.target}: env {e.rollout.outcome}, "
                      f"robot built {e.robot_built}, standing {e.standing}" for e in picked)
    record_robot(path, [e.logs for e in picked],
                 [e.execution.intended.sizes / 2 for e in picked if e.execution], title=title)
    rows = read_robot_recording(path)
    print(f"recording: {path} ({rows.get('robot/joints/right_s0', 0)} steps, "
          f"{rows.get('robot/camera', 0)} frames); watch with `rerun {path}`")


def policy_note(blocks: int, run: str, given: bool) -> str:
    """Where the ``blocks``-block policy comes from: the run given with ``--run-N`` or trained
    here, and what its results.json says it is (agent, reward, Q network, target, steps)."""
    path = Path(run) / "results.json"
    cfg = (json.loads(path.read_text()).get("config") or {}) if path.is_file() else {}
    target = ", Double DQN target (ours)" if cfg.get("double_dqn") else ""
    what = (f": {str(cfg.get('agent')).upper()} with the {cfg.get('reward')} reward, a Q network "
            f"of 2 x {cfg.get('hidden')} hidden units{target}, {cfg.get('steps')} training steps"
            if cfg else "")
    source = (f"the run given with --run-{blocks}" if given
              else "the run this recipe trains (reused once finished)")
    return f"{blocks} blocks: the policy of {source} ({run}{what})."


def notes_for(extra: dict[str, Any], scale: str, reward: str, sources: Sequence[str]) -> str:
    """The notes: what the rows are, where each policy comes from (``sources``), and per block
    count how the backends and Baxter agreed."""
    paper = ", ".join(f"{n} blocks {gdqn_sr(n)}" for n in STACKING_BLOCKS)
    lines = [f"Scale {scale}; a policy this recipe trains (no --run-N) is {variant(reward)} "
             f"({reward} reward). "
             f"{' '.join(sources)} Training-run rows: "
             "the test epochs of the policy's own training "
             "run (one seed, so no spread); the policy rolled below is its best epoch's. Other "
             "rows: SR ± binomial standard error. Env rows: first episode of each of K "
             "batched envs (one seed, so every backend sees the same targets and spawns). Baxter "
             "rows: single episodes rolled in the pybullet env, executed on a 3 cm grid (the env's "
             "5 cm cell is outside Baxter's verified workspace) with each block 2 mm narrower "
             "than its cells, so side-by-side neighbours stand 2 mm apart; success = env success "
             "AND every block within tau (3 mm) of the target AND standing after 2 s of physics. "
             "The paper has no robot number for target stacking and no placement reward ('-'); "
             f"its env-only GDQN (sparse reward, 1M steps) SR is {paper}."]
    for n, s in extra.items():
        if not any(s["episodes_differing_from_grid"].values()):
            lines.append(f"{n}: the {len(s['outcomes'])} backends judged every episode alike (no knife-edge "
                         "structure reached): the env gaps are the policy's, not the physics'.")
        if any(" during move " in lost for lost in s["env_successes_lost_by_robot"]):
            lines.append(f"{n}: a block disturbed while the next block moves in beside it is a "
                         "neighbour: control error beyond the 2 mm side gap lets the held block "
                         "(a 2000 N fixed grasp) penetrate it and pybullet pushes the free block "
                         "out. The env cannot see this: its moving block moves without physics.")
        lines.append(f"{n}: outcomes {s['outcomes']}; episodes whose outcome differs from grid: "
                     f"{s['episodes_differing_from_grid']}; env successes Baxter lost: "
                     f"{len(s['env_successes_lost_by_robot'])} ("
                     f"{'; '.join(s['env_successes_lost_by_robot']) or 'none'}).")
    return "\n\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = recipe_parser(__doc__.splitlines()[0], scales=tuple(SCALES), runs="runs/baxter", seeds=False)
    p.add_argument("--run-2", default=None, help="finished 2-block run folder (policy_best.pt)")
    p.add_argument("--run-3", default=None, help="finished 3-block run folder (policy_best.pt)")
    p.add_argument("--run-4", default=None, help="finished 4-block run folder (policy_best.pt)")
    p.add_argument("--reward", default="placement", choices=REWARDS.names(),
                   help="reward of the GDQN policies trained here (placement = GDQN+PL, ours)")
    p.add_argument("--blocks", default="2,3,4", help="comma-separated block counts (2, 3, 4)")
    p.add_argument("--record", default="runs/baxter/episode.rrd", help="rerun file (.rrd)")
    p.add_argument("--backends", default=",".join(BACKENDS),
                   help="comma-separated engines that judge the env episodes, grid first")
    add_policy_flag(p)
    args = parse_recipe(p, argv)
    backends = parse_backends(p, args.backends)
    set_threads(1)
    start, (_, episodes, robot_eps) = time.perf_counter(), SCALES[args.scale]
    if args.fingerprint:  # a replay's own folder, emptied first; its recording goes there too
        shutil.rmtree(args.runs / FINGERPRINT_FOLDER, ignore_errors=True)
        episodes, robot_eps = FINGERPRINT_EPISODES, FINGERPRINT_ROBOT_EPISODES
        args = args.replace(record=str(args.runs / FINGERPRINT_FOLDER / "episode.rrd"))
    rows, extra, robot = [], {}, {}
    blocks = [int(b) for b in args.blocks.split(",")]
    if unknown := [b for b in blocks if b not in SCALES[args.scale][0]]:
        p.error(f"--blocks {args.blocks}: no policy steps for {unknown} blocks; choose from "
                f"{', '.join(map(str, SCALES[args.scale][0]))}")
    runs = {n: str(run) for n, run in policy_runs(args, blocks).items()}
    given, rates = given_runs(args, blocks), run_policy_sr(args, runs)
    for n in blocks:
        policy = load_policy(runs[n])
        outcomes = env_rates(policy, n, episodes, args.seed, backends)
        robot[n] = robot_runs(policy, n, robot_eps, args.seed,
                              None if args.fingerprint else FRAME_EVERY)
        trained = training_row(n, Path(runs[n]), rates)
        new = [*([trained] if trained else []), *rows_for(n, outcomes, robot[n])]
        rows += new
        extra[f"{n} blocks"] = summary(outcomes, robot[n], args.seed)
        if str(n) in rates.runs:
            extra[f"{n} blocks"]["policy_sr"] = {"episodes": rates.episodes,
                                                 "runs": rates.runs[str(n)]}
        if args.fingerprint:
            extra[f"{n} blocks"]["fingerprint"] = fingerprint_extra(policy, Path(runs[n]),
                                                                   outcomes, robot[n])
        for row in new:
            print(f"{row.label}: SR {row.ours['SR']:.3f}")
    record(Path(args.record), robot)
    write_results(NAME, rows, title="Target stacking: env backends vs Baxter-executed (SR)",
                  config={"scale": args.scale, "seed": args.seed, "runs": runs,
                          "reward": args.reward, "env_episodes": episodes,
                          "robot_episodes": robot_eps, **args.marks()},
                  wall_time_s=time.perf_counter() - start,
                  notes="\n\n".join(filter(None, [
                      notes_for(extra, args.scale, args.reward,
                                [policy_note(n, runs[n], n in given) for n in blocks]),
                      rates.note(POLICY_LIMIT).strip()])),
                  out_dir=args.results, extra=extra)
    return 0


if __name__ == "__main__":
    sys.exit(main())
