"""`goalrl vision train` and `goalrl vision eval`: fit and evaluate the stability classifier."""

from __future__ import annotations

import argparse
import json
from typing import Any


def _groups(text: str | None) -> list[str] | None:
    """``"all"``/None -> None (every group in the dataset); ``"4B-2D-Uni,6B-2D-Uni"`` -> list."""
    if text is None or text == "all":
        return None
    groups = [g.strip() for g in text.split(",") if g.strip()]
    if not groups:
        raise ValueError(f"no scene groups in {text!r}")
    return groups


def register(subparsers: Any) -> None:
    """Add the ``vision`` command with ``train`` and ``eval`` subcommands."""
    vision = subparsers.add_parser("vision", help="visual stability prediction (train / eval)")
    sub = vision.add_subparsers(dest="vision_command", metavar="SUBCOMMAND", required=True)
    _register_train(sub)
    _register_eval(sub)


def _register_train(sub: Any) -> None:
    from goalrl.vision.config import TrainConfig

    d = TrainConfig(data="", out="")
    p = sub.add_parser("train", help="train a stability classifier on a tower dataset")
    p.add_argument("--data", required=True, help="dataset folder (goalrl data generate)")
    p.add_argument("--out", required=True, help="run folder to write")
    p.add_argument("--train-groups", default=None, help="comma-separated groups, or all (default)")
    p.add_argument("--test-groups", default=None, help="comma-separated groups, or all (default)")
    p.add_argument("--model", default=d.model, choices=["vgg", "resnet"])
    p.add_argument("--epochs", type=int, default=d.epochs)
    p.add_argument("--train-per-group", type=int, default=None, help="cap training scenes/group")
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--lr", type=float, default=d.lr, help="peak AdamW learning rate")
    p.add_argument("--weight-decay", type=float, default=d.weight_decay)
    p.add_argument("--image-size", type=int, default=d.image_size, help="input size in pixels")
    p.add_argument("--masks", action="store_true", help="train on foreground masks, not RGB")
    p.add_argument("--no-augment", action="store_true", help="turn augmentation off")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--threads", type=int, default=d.threads, help="torch CPU threads")
    p.add_argument("--eval-every", type=int, default=d.eval_every)
    p.set_defaults(func=_train)


def _register_eval(sub: Any) -> None:
    p = sub.add_parser("eval", help="evaluate a trained run; writes RUN/eval.json")
    p.add_argument("--run", required=True, help="run folder written by goalrl vision train")
    p.add_argument("--data", required=True, help="dataset folder")
    p.add_argument("--groups", default=None, help="test groups (default: the run's test groups)")
    p.add_argument("--record", default=None, help="log images, CAMs and P(stable) to FILE.rrd")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    p.set_defaults(func=_eval)


def _train(args: argparse.Namespace) -> int:
    from goalrl.vision.train import TrainConfig, fit

    cfg = TrainConfig(
        data=args.data, out=args.out, model=args.model,
        train_groups=_groups(args.train_groups), test_groups=_groups(args.test_groups),
        train_per_group=args.train_per_group, epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
        weight_decay=args.weight_decay, image_size=args.image_size, masks=args.masks,
        augment=not args.no_augment, seed=args.seed, threads=args.threads,
        eval_every=args.eval_every,
    )
    report = fit(cfg)
    _print_report(report)
    return 0


def _eval(args: argparse.Namespace) -> int:
    from goalrl.core.threads import set_threads
    from goalrl.vision.predict import evaluate_run

    set_threads(args.threads)
    report = evaluate_run(args.run, args.data, _groups(args.groups), record=args.record)
    _print_report(report)
    return 0


def _print_report(report: dict[str, Any]) -> None:
    print(f"accuracy {report['accuracy']:.3f} on {report['n']} test images")
    for group, acc in report["accuracy_per_group"].items():
        base = report["majority_baseline_per_group"][group]
        print(f"  {group:<14} {acc:.3f}  (majority {base:.3f}, n={report['n_per_group'][group]})")
    print(json.dumps({"eval": f"{report['run']}/eval.json"}))
