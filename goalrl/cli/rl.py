"""CLI: ``goalrl rl train`` (GDQN / DQN training run) and ``goalrl replay FILE.rrd``."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from typing import Any

from goalrl.agents.config import AGENTS, BACKENDS, ENVS, REWARDS

RL_SUBPARSERS: dict[str, Any] = {}  # the ``rl`` sub-subparsers, for modules adding ``rl <cmd>``


def register(subparsers: Any) -> None:
    """Add ``rl train`` and ``replay`` to the ``goalrl`` parser."""
    rl = subparsers.add_parser("rl", help="goal-conditioned reinforcement learning (GDQN)")
    rl_sub = rl.add_subparsers(dest="rl_command", metavar="RL_COMMAND")
    RL_SUBPARSERS["rl"] = rl_sub
    _add_train(rl_sub)
    replay = subparsers.add_parser("replay", help="open (or summarize) a rerun recording")
    replay.add_argument("file", help="a .rrd file written by --record")
    replay.add_argument("--print", action="store_true", help="summarize even where a display exists")
    replay.set_defaults(func=replay_command)


def _add_train(rl_sub: Any) -> None:
    p = rl_sub.add_parser("train", help="train GDQN / DQN with the paper's epoch protocol")
    p.add_argument("--env", choices=ENVS, required=True)
    p.add_argument("--out", required=True, help="run folder (results.json, checkpoints, curve)")
    p.add_argument("--size", type=int, default=5, help="gridworld side (navigation)")
    p.add_argument("--blocks", type=int, default=2, help="number of blocks (stacking)")
    p.add_argument("--agent", choices=AGENTS, default="gdqn")
    p.add_argument("--reward", choices=REWARDS, default="sparse")
    p.add_argument("--her", action="store_true", help="hindsight relabelling ('future')")
    p.add_argument("--backend", choices=BACKENDS, default="grid")
    p.add_argument("--steps", type=int, default=None, help="total training steps (scales schedule)")
    p.add_argument("--epochs", type=int, default=100)
    p.add_argument("--n-envs", type=int, default=64, help="envs per collector batch")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--record", default=None, metavar="FILE.rrd", help="record test episodes")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=train_command)


def train_command(args: argparse.Namespace) -> int:
    """Handler of ``goalrl rl train``: prints the headline numbers, returns 0."""
    from goalrl.agents.config import TrainConfig
    from goalrl.agents.trainer import train
    from goalrl.core.threads import set_threads

    set_threads()
    cfg = TrainConfig(
        env=args.env, size=args.size, blocks=args.blocks, agent=args.agent, reward=args.reward,
        her=args.her, backend=args.backend, steps=args.steps, epochs=args.epochs,
        n_envs=args.n_envs, frames_per_batch=4 * args.n_envs, seed=args.seed, record=args.record,
    )
    res = train(cfg, args.out, progress=not args.no_progress)
    line = f"success_rate {res['success_rate']:.3f} (best epoch {res['best_epoch']})"
    if res["overlap_ratio"] is not None:
        line += f", overlap_ratio {res['overlap_ratio']:.3f}"
    print(f"{line}, final {res['final_success_rate']:.3f}, {res['wall_time_s']:.1f} s -> {args.out}")
    return 0


def replay_command(args: argparse.Namespace) -> int:
    """Open the rerun viewer where a display exists; otherwise print what the file holds."""
    from goalrl.core.recording import summarize_recording

    summary = summarize_recording(args.file)
    viewer = shutil.which("rerun")
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if viewer and has_display and not args.print:
        return subprocess.call([viewer, args.file])
    print(
        f"{args.file}: {summary['episodes']} episodes, {summary['steps']} steps, "
        f"{summary['successes']} successes"
    )
    print("entities: " + ", ".join(summary["entities"]))
    if not has_display:
        print("(no display: run `rerun FILE.rrd` on a machine with one to watch it)", file=sys.stderr)
    return 0
