"""`goalrl vision train` and `goalrl vision eval`: fit and evaluate the stability classifier.

Two views: ``goalrl vision train --data DATA --views front,side --side-data SIDE ...``, SIDE drawn
with ``goalrl data view DATA --out SIDE --azimuth 90 --own-scale``; ``vision eval`` reads the side
view the run was trained with unless given ``--side-data`` (the side view of its ``--data``).
"""

from __future__ import annotations

import argparse
import json
from contextlib import nullcontext
from pathlib import Path
from typing import Any

from goalrl.cli.run_folder import RESUME, add_run_folder_flags, finished_elsewise, run_folder
from goalrl.core.flags import RegistryChoice, add_flags, config_from_args, split_list

# what vision train writes into --out (--overwrite removes these and nothing else)
VISION_OWNED = ("model.pt", "config.json", "eval.json", "history.json", "provenance.json",
                "learning_curve.png")


def register(subparsers: Any) -> None:
    """Add the ``vision`` command with ``train`` and ``eval`` subcommands."""
    vision = subparsers.add_parser("vision", help="visual stability prediction (train / eval)")
    sub = vision.add_subparsers(dest="vision_command", metavar="SUBCOMMAND", required=True)
    _register_train(sub)
    _register_eval(sub)


def _register_train(sub: Any) -> None:
    from goalrl.vision.config import TrainConfig
    from goalrl.vision.registry import MODELS

    p = sub.add_parser("train", help="train a stability classifier on a tower dataset")
    add_flags(p, TrainConfig, required=("data", "out"), skip=("progress",),
              choices={"model": RegistryChoice("model", MODELS.names)})
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_run_folder_flags(p)
    p.set_defaults(func=_train)


def _register_eval(sub: Any) -> None:
    p = sub.add_parser("eval", help="evaluate a trained run; writes RUN/eval.json")
    p.add_argument("--run", required=True, help="run folder written by goalrl vision train")
    p.add_argument("--data", required=True, help="dataset folder")
    p.add_argument("--groups", type=split_list, default=None, metavar="A,B|all",
                   help="test groups (default: the run's test groups)")
    p.add_argument("--record", default=None,
                   help="log images, CAMs and P(stable) to FILE.rrd (default: no recording)")
    p.add_argument("--side-data", default=None, metavar="DIR",
                   help="a two-view run's side view of --data (default: the one it was trained "
                        "with)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_eval)


def _train(args: argparse.Namespace) -> int:
    """``vision train``: config and ``--out`` checked first (``goalrl.cli.run_folder``)."""
    from goalrl.towers.layout import index_path
    from goalrl.vision.data import check_split_memory
    from goalrl.vision.predict import evaluate_run
    from goalrl.vision.train import TrainConfig, fit

    cfg = config_from_args(TrainConfig, args, progress=not args.no_progress)
    cfg.validate()
    if index_path(Path(cfg.data)).is_file():  # before --out is touched (or, --overwrite, deleted);
        check_split_memory(cfg.data, cfg.train_groups, cfg.test_groups,  # without a dataset,
                           cfg.image_size, cfg.masks, cfg.train_per_group,  # --out is checked first
                           side_dir=cfg.side_data)  # a side view of other scenes: before --out too
    with run_folder(cfg.out, args, "vision train", VISION_OWNED) as how:
        if how == RESUME:
            if cfg.finished_in(cfg.out):
                _print_report(evaluate_run(cfg.out, cfg.data, cfg.test_groups, progress=cfg.progress))
                return 0
            if (Path(cfg.out) / "model.pt").is_file():
                raise finished_elsewise(cfg.out)
        _print_report(fit(cfg))
    return 0


def _eval(args: argparse.Namespace) -> int:
    from goalrl.core.folders import folder_lock
    from goalrl.core.recording import check_record_path
    from goalrl.core.threads import set_threads
    from goalrl.vision.predict import evaluate_run

    if args.record is not None:
        check_record_path(args.record)
    set_threads(args.threads)
    busy = (f"--run {args.run} is being written by another goalrl command (it holds the folder's "
            "lock); wait for it to finish")
    # RUN/eval.json is written into the run folder: not while a vision train writes it
    with folder_lock(args.run, busy, create=False) if Path(args.run).is_dir() else nullcontext():
        report = evaluate_run(args.run, args.data, args.groups, record=args.record,
                              progress=not args.no_progress, side_data=args.side_data)
    _print_report(report)
    return 0


def _print_report(report: dict[str, Any]) -> None:
    print(f"accuracy {report['accuracy']:.3f} on {report['n']} test images")
    for group, acc in report["accuracy_per_group"].items():
        base = report["majority_baseline_per_group"][group]
        print(f"  {group:<14} {acc:.3f}  (majority {base:.3f}, n={report['n_per_group'][group]})")
    print(json.dumps({"eval": f"{report['run']}/eval.json"}))
