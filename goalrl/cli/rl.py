"""CLI: ``goalrl rl train`` (GDQN / DQN training run), ``goalrl rl eval RUN`` (a checkpoint on fresh
episodes), ``goalrl rl pick RUN`` (a checkpoint picked on validation episodes, then tested) and
``goalrl replay FILE.rrd``."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from goalrl.cli.run_folder import RESUME, add_run_folder_flags, finished_elsewise, run_folder
from goalrl.core.flags import RegistryChoice, add_flags, config_from_args

RESULTS_NAME = "results.json"  # what goalrl.agents.trainer.train writes last
# what rl train writes into --out (--overwrite removes these and nothing else): the trainer's files,
# its resume state, the metrics of the csv / tensorboard logger and wandb's folder
RL_OWNED = (RESULTS_NAME, "policy_best.pt", "policy_final.pt", "learning_curve.png", "resume.pt",
            "metrics", "wandb", "checkpoints")

RL_SUBPARSERS: dict[str, Any] = {}  # the ``rl`` sub-subparsers, for modules adding ``rl <cmd>``


def register(subparsers: Any) -> None:
    """Add ``rl train``, ``rl eval`` and ``replay`` to the ``goalrl`` parser."""
    rl = subparsers.add_parser("rl", help="goal-conditioned reinforcement learning (GDQN)")
    rl_sub = rl.add_subparsers(dest="rl_command", metavar="RL_COMMAND")
    RL_SUBPARSERS["rl"] = rl_sub
    _add_train(rl_sub)
    _add_eval(rl_sub)
    _add_pick(rl_sub)
    replay = subparsers.add_parser("replay", help="open (or summarize) a rerun recording")
    replay.add_argument("file", help="a .rrd file written by --record")
    replay.add_argument("--print", action="store_true", help="summarize even where a display exists")
    replay.set_defaults(func=replay_command)


def _choices() -> dict[str, RegistryChoice]:
    """``--env``, ``--agent``, ``--reward``, ``--backend`` take the names of their registries."""
    from goalrl.agents.config import ARCHS, LOGGERS
    from goalrl.agents.registry import AGENTS
    from goalrl.backends import available_backends
    from goalrl.core.devices import DEVICES
    from goalrl.envs.registry import ENVS, REWARDS
    from goalrl.envs.targets import POOLS

    return {"env": RegistryChoice("env", ENVS.names), "agent": RegistryChoice("agent", AGENTS.names),
            "reward": RegistryChoice("reward", REWARDS.names),
            "backend": RegistryChoice("backend", available_backends),
            "judge": RegistryChoice("backend", available_backends),
            "pool": RegistryChoice("target pool", lambda: sorted(POOLS)),
            "arch": RegistryChoice("arch", lambda: ARCHS), "device": RegistryChoice("device", lambda: DEVICES),
            "logger": RegistryChoice("logger", lambda: LOGGERS)}


def _add_train(rl_sub: Any) -> None:
    from goalrl.agents.config import TrainConfig

    p = rl_sub.add_parser("train", help="train GDQN / DQN with the paper's epoch protocol")
    p.add_argument("--out", required=True, help="run folder (results.json, checkpoints, curve, metrics)")
    add_flags(p, TrainConfig, required=("env",), skip=("frames_per_batch",), choices=_choices())
    p.add_argument("--double", dest="double_dqn", action="store_true", default=argparse.SUPPRESS,
                   help="alias of --double-dqn (Double DQN; the paper's loss is vanilla DQN)")
    p.add_argument("--max-steps", dest="max_episode_steps", type=int, default=argparse.SUPPRESS,
                   help="alias of --max-episode-steps (truncate episodes after this many steps)")
    p.add_argument("--frames-per-batch", type=int, default=None,
                   help="env steps per collector iteration, a multiple of n_envs (default: 4 * n_envs)")
    p.add_argument("--keep-every", type=int, default=0, metavar="K",
                   help="also keep every K-th test epoch's weights in OUT/checkpoints, for "
                        "`goalrl rl pick` (ours; default 0: best and final only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_run_folder_flags(p, resume_help=(
        "--out holds a run: reuse it when finished with this same config; when it was killed, go "
        "on from its last finished test epoch (RUN/resume.pt), to the numbers of a run never "
        "interrupted"))
    p.set_defaults(func=train_command)


def train_command(args: argparse.Namespace) -> int:
    """Handler of ``goalrl rl train``: prints the headline numbers, returns 0.

    The config and ``--out`` are checked before any work (``goalrl.cli.run_folder``)."""
    from goalrl.agents.config import TrainConfig
    from goalrl.agents.trainer import train
    from goalrl.core.threads import set_threads
    from goalrl.experiments.runs import cached_result

    cfg = config_from_args(TrainConfig, args, frames_per_batch=args.frames_per_batch or 4 * args.n_envs)
    cfg.validate()
    if args.keep_every < 0:
        raise ValueError(f"--keep-every must be >= 0 (0: best and final only), got {args.keep_every}")
    with run_folder(args.out, args, "rl train", RL_OWNED) as how:
        resume = how == RESUME
        if resume:
            res = cached_result(cfg, Path(args.out))
            if res is not None:
                _print_results(res, args.out, reused=True)
                return 0
            if (Path(args.out) / RESULTS_NAME).is_file():
                raise finished_elsewise(args.out)
        set_threads()
        # an unfinished run goes on from its last finished test epoch (goalrl.agents.resume)
        res = train(cfg, args.out, progress=not args.no_progress, resume=resume,
                    keep_every=args.keep_every)
        _print_results(res, args.out)
    return 0


def _add_eval(rl_sub: Any) -> None:
    from goalrl.agents.evaluate import (  # torch-free at import
        DEFAULT_SEED,
        MAX_EPISODES,
        SPLIT_BY,
        SPLITS,
    )

    p = rl_sub.add_parser("eval", help="roll a finished run's checkpoint greedily on fresh episodes "
                          "of its env (stacking; navigation under a time limit of 4 x (H + W) "
                          "steps, a time-out a failure)")
    p.add_argument("run", help="run folder of goalrl rl train (policy_best.pt / policy_final.pt)")
    p.add_argument("--checkpoint", default="best", metavar="{best,final,epochN}",
                   help="best test epoch (the paper's), the last epoch, or an epoch kept by "
                        "--keep-every")
    p.add_argument("--episodes", type=int, default=300,
                   help=f"envs, one episode each, rolled as one batch (at most {MAX_EPISODES}: "
                        "about 4 KB each)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help="seed of the episodes (the unseen recipes')")
    p.add_argument("--split", choices=SPLITS, default=None,
                   help="stacking-unseen: its train or held-out structures (default: the run's)")
    p.add_argument("--split-by", choices=SPLIT_BY, default=None,
                   help="stacking-unseen: what its split hashes, shape (v1) or grid (v0) (default: "
                        "the run's; a run from before v1 names none and trained on grid)")
    p.add_argument("--loop-guard", action="store_true",
                   help="never repeat an action from an observation (goalrl.agents.loop_guard, ours)")
    p.add_argument("--json", metavar="FILE", default=None, help="also write the numbers to FILE (default: print only)")
    p.set_defaults(func=eval_command)


def eval_command(args: argparse.Namespace) -> int:
    """Handler of ``goalrl rl eval``: SR and the outcome counts of the first episode per env."""
    import json

    from goalrl.agents.evaluate import MAX_EPISODES, evaluate_checkpoint
    from goalrl.core.io import atomic_write_text
    from goalrl.core.threads import set_threads

    if args.episodes > MAX_EPISODES:  # before the checkpoint is read
        raise ValueError(f"--episodes must be <= {MAX_EPISODES} (one env each, rolled as one "
                         f"batch), got {args.episodes}")
    if args.json:
        _check_json_path(args.json)  # before the episodes: a bad path is refused in a second
    set_threads()
    ev = evaluate_checkpoint(args.run, which=args.checkpoint, episodes=args.episodes, seed=args.seed,
                             split=args.split, guard=args.loop_guard, split_by=args.split_by)
    counts = ev.counts()
    where = f", {args.split} structures" if args.split else ""
    where += f", split by {args.split_by}" if args.split_by else ""
    guard = ", loop guard" if args.loop_guard else ""
    print(f"success_rate {ev.success_rate:.3f} over {args.episodes} episodes ({args.checkpoint} "
          f"checkpoint{where}{guard}): " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    if args.json:
        payload = {"run": args.run, "checkpoint": args.checkpoint, "episodes": args.episodes,
                   "seed": args.seed, "split": args.split, "split_by": args.split_by,
                   "loop_guard": args.loop_guard,
                   "success_rate": ev.success_rate, "counts": counts}
        atomic_write_text(Path(args.json), json.dumps(payload, indent=2) + "\n")
    return 0


def _add_pick(rl_sub: Any) -> None:
    from goalrl.agents.evaluate import DEFAULT_SEED, MAX_EPISODES, SPLIT_BY, SPLITS
    from goalrl.agents.pick import VALIDATION_SEED

    p = rl_sub.add_parser("pick", help="roll every checkpoint of a run (best, final, --keep-every's) "
                          "on validation episodes, pick the highest SR and test it on fresh ones (ours)")
    p.add_argument("run", help="run folder of goalrl rl train")
    p.add_argument("--episodes", type=int, default=500, help="validation episodes per checkpoint")
    p.add_argument("--seed", type=int, default=VALIDATION_SEED, help="seed of the validation episodes")
    p.add_argument("--test-episodes", type=int, default=2000,
                   help=f"fresh episodes the pick is tested on (0: none; at most {MAX_EPISODES})")
    p.add_argument("--test-seed", type=int, default=DEFAULT_SEED,
                   help="seed of the test episodes (rl eval's; not the validation seed)")
    p.add_argument("--split", choices=SPLITS, default=None,
                   help="stacking-unseen: the structures to pick on, train in a held-out study "
                        "(default: the run's)")
    p.add_argument("--test-split", choices=SPLITS, default=None,
                   help="stacking-unseen: the structures the pick is tested on (default: --split)")
    p.add_argument("--split-by", choices=SPLIT_BY, default=None,
                   help="stacking-unseen: what its split hashes (default: the run's)")
    p.add_argument("--ensemble", type=int, default=0, metavar="K",
                   help="also roll the mean-Q ensemble of the K best checkpoints on validation "
                        "(distinct epochs) on the validation and test episodes (ours; default 0: none)")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="also draw the validation SR per checkpoint against its epoch (default: none)")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="also write the numbers to FILE (default: print only)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=pick_command)


def pick_command(args: argparse.Namespace) -> int:
    """Handler of ``goalrl rl pick``: each checkpoint's validation SR, the pick and its test SR."""
    import json

    from goalrl.agents.pick import evaluate_pick, pick_checkpoint
    from goalrl.core.io import atomic_write_text
    from goalrl.core.threads import set_threads

    _check_pick_args(args)  # before any rollout
    set_threads()
    pick = pick_checkpoint(args.run, episodes=args.episodes, seed=args.seed, split=args.split,
                           split_by=args.split_by, progress=not args.no_progress)
    rates = pick.rates()
    print(f"validation SR over {args.episodes} episodes (seed {args.seed}), {len(rates)} checkpoints: "
          + ", ".join(f"{n} {rates[n]:.3f}" for n in rates if n in ("best", "final"))
          + f"; picked {pick.picked} {rates[pick.picked]:.3f} (a maximum: optimistic)")
    payload: dict[str, Any] = {
        "run": args.run, "picked": pick.picked, "split_by": args.split_by,
        "validation": {"episodes": args.episodes, "seed": args.seed, "split": args.split,
                       "success_rate": rates},
        "test": None, "ensemble": None}
    test = None
    if args.test_episodes:
        test = evaluate_pick(args.run, pick, episodes=args.test_episodes, seed=args.test_seed,
                             split=args.test_split or args.split, split_by=args.split_by)
        print(f"test SR of {pick.picked} over {args.test_episodes} fresh episodes (seed "
              f"{args.test_seed}): {_outcome_text(test)}")
        payload["test"] = {"episodes": args.test_episodes, "seed": args.test_seed,
                           "split": args.test_split or args.split, **_outcome_json(test)}
    if args.ensemble:
        payload["ensemble"] = _pick_ensemble(args, pick)
    if args.plot:
        from goalrl.agents.pick import plot_pick

        print(f"wrote {plot_pick(args.run, pick, test, args.plot)}")
    if args.json:
        atomic_write_text(Path(args.json), json.dumps(payload, indent=2) + "\n")
    return 0


def _check_pick_args(args: argparse.Namespace) -> None:
    """ValueError naming the flag for a bad count, a test seed that is the validation seed, or
    an output path in no folder."""
    from goalrl.agents.evaluate import MAX_EPISODES

    if args.ensemble < 0:
        raise ValueError(f"--ensemble must be >= 0 (0: none), got {args.ensemble}")
    for flag, n, low in (("--episodes", args.episodes, 1), ("--test-episodes", args.test_episodes, 0)):
        if not low <= n <= MAX_EPISODES:
            raise ValueError(f"{flag} must be in [{low}, {MAX_EPISODES}], got {n}")
    if args.test_episodes and args.test_seed == args.seed:
        raise ValueError(f"--test-seed {args.test_seed} is the validation --seed: the pick's own "
                         f"episodes would be its test; choose another")
    for flag, path in (("--json", args.json), ("--plot", args.plot)):
        if path:
            _check_json_path(path, flag)


def _pick_ensemble(args: argparse.Namespace, pick: Any) -> dict[str, Any]:
    """``rl pick --ensemble K``: the mean-Q ensemble of the K best checkpoints on validation,
    rolled on the validation episodes and (with --test-episodes) the test ones; printed and
    returned for the JSON."""
    from goalrl.agents.pick import checkpoint_epochs, evaluate_ensemble

    members = pick.top(args.ensemble, checkpoint_epochs(args.run, pick.validation))
    val = evaluate_ensemble(args.run, members, episodes=args.episodes, seed=args.seed,
                            split=args.split, split_by=args.split_by)
    out: dict[str, Any] = {"members": members, "validation_success_rate": val.success_rate,
                           "test": None}
    line = f"ensemble of {len(members)} ({', '.join(members)}): validation SR {val.success_rate:.3f}"
    if args.test_episodes:
        test = evaluate_ensemble(args.run, members, episodes=args.test_episodes,
                                 seed=args.test_seed, split=args.test_split or args.split,
                                 split_by=args.split_by)
        out["test"] = _outcome_json(test)
        line += f"; test SR {_outcome_text(test)}"
    print(line)
    return out


def _outcome_text(ev: Any) -> str:
    return (f"{ev.success_rate:.3f} +- {ev.standard_error:.3f}: "
            + ", ".join(f"{k} {v}" for k, v in ev.counts().items()))


def _outcome_json(ev: Any) -> dict[str, Any]:
    return {"success_rate": ev.success_rate, "standard_error": ev.standard_error,
            "counts": ev.counts()}


def _check_json_path(path: str, flag: str = "--json") -> None:
    """ValueError naming ``flag`` for a folder or a file in a missing folder."""
    file = Path(path)
    parent = file.parent if str(file.parent) else Path(".")
    if file.is_dir():
        kind = "FILE.png" if flag == "--plot" else "FILE.json"
        raise ValueError(f"{flag} {path} is a folder; give a {kind}")
    if not parent.is_dir():
        raise ValueError(f"{flag} {path}: folder {parent} does not exist")


def _print_results(res: dict[str, Any], out: str, reused: bool = False) -> None:
    line = f"success_rate {res['success_rate']:.3f} (best epoch {res['best_epoch']})"
    if res["overlap_ratio"] is not None:
        line += f", overlap_ratio {res['overlap_ratio']:.3f}"
    how = "reused" if reused else f"{res['wall_time_s']:.1f} s"
    print(f"{line}, final {res['final_success_rate']:.3f}, {how} -> {out}")


def replay_command(args: argparse.Namespace) -> int:
    """Open the rerun viewer where a display exists; otherwise print what the file holds."""
    from goalrl.core.recording import describe_recording, summarize_recording

    summary = summarize_recording(args.file)  # a missing, foreign or truncated file: one line
    viewer = shutil.which("rerun")
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if viewer and has_display and not args.print:
        return subprocess.call([viewer, args.file])
    print(describe_recording(args.file, summary))
    print("entities: " + ", ".join(summary["entities"]))
    if not has_display:
        print("(no display: run `rerun FILE.rrd` on a machine with one to watch it)", file=sys.stderr)
    return 0
