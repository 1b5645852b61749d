"""`goalrl data generate`: the tower dataset (see goalrl.towers.writer and docs/dataset.md)."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    data = sub.add_parser("data", help="tower datasets")
    data_sub = data.add_subparsers(dest="data_command", metavar="SUBCOMMAND", required=True)
    p = data_sub.add_parser(
        "generate",
        help="generate (or resume) a tower dataset: images, masks, after-frames, labels",
        description="Generate the paper's tower dataset; rerun the same command to resume.",
    )
    p.add_argument("--out", required=True, help="output folder (new, empty, or this same dataset)")
    p.add_argument("--groups", default="all", help="'all' or comma-separated groups, e.g. 4B-2D-Uni,10B-3D-NonUni")
    p.add_argument("--per-group", type=int, default=1000, help="scenes per group (default 1000, the paper's)")
    p.add_argument("--image-size", type=int, default=224, help="image side in px, 32..800 (default 224)")
    p.add_argument("--backend", default="pybullet", help="labelling physics: pybullet | pymunk (2D groups)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--executor", default="local", help="local (process pool) | ray (RAY_ADDRESS or local)")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument("--natural-rate", action="store_true", help="keep the natural stable rate (no 50/50 balancing)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_generate)


def parse_groups(text: str) -> tuple[str, ...]:
    """'all' -> every scene group; else the comma-separated names (validated by the generator)."""
    from goalrl.towers.sampling import SCENE_GROUPS

    if text.strip() == "all":
        return SCENE_GROUPS
    return tuple(g.strip() for g in text.split(",") if g.strip())


def run_generate(args: argparse.Namespace) -> int:
    from goalrl.towers.writer import GenerateConfig, generate

    config = GenerateConfig(
        groups=parse_groups(args.groups), per_group=args.per_group, image_size=args.image_size,
        backend=args.backend, seed=args.seed, natural_rate=args.natural_rate,
    )
    report = generate(args.out, config, args.workers, args.executor, progress=not args.no_progress)
    print(f"{report.root}: {report.built} scenes built, {report.resumed} already there")
    print(json.dumps(report.summary["groups"], indent=1))
    return 0
