"""`goalrl data generate`: the tower dataset (see goalrl.towers.writer and docs/dataset.md).

The flags are generated from ``goalrl.towers.jobs.GenerateConfig``; ``--backend`` takes any name in
the backend registry (``goalrl.backends.BACKENDS``).
"""

from __future__ import annotations

import argparse
import json

from goalrl.core.flags import RegistryChoice, add_flags, config_from_args


def register(sub: argparse._SubParsersAction) -> None:
    from goalrl.backends.base import BACKENDS
    from goalrl.towers.jobs import CAMERAS, GenerateConfig
    from goalrl.towers.sampling import GENERATORS

    data = sub.add_parser("data", help="tower datasets")
    data_sub = data.add_subparsers(dest="data_command", metavar="SUBCOMMAND", required=True)
    p = data_sub.add_parser(
        "generate",
        help="generate (or resume) a tower dataset: images, masks, after-frames, labels",
        description="Generate the paper's tower dataset; rerun the same command to resume.",
    )
    p.add_argument("--out", required=True, help="output folder (new, empty, or this same dataset)")
    add_flags(p, GenerateConfig, defaults={"groups": None, "per_group": 1000},
              choices={"backend": RegistryChoice("backend", BACKENDS.names),
                       "generator": RegistryChoice("generator", GENERATORS.names),
                       "camera": RegistryChoice("camera", CAMERAS.names)})
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--executor", default="local",
                   help="local (process pool) | ray (RAY_ADDRESS or a local Ray) (default: local)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_generate)
    _register_view(data_sub)


def _register_view(data_sub: argparse._SubParsersAction) -> None:
    p = data_sub.add_parser(
        "view",
        help="draw a finished dataset's scenes again from another camera (same labels, no physics)",
        description="Render every scene of SRC from another camera into a new dataset "
                    "(goalrl.towers.views; images and masks, no after frames). The side view at "
                    "the dataset's own scale: --azimuth 90 --own-scale.",
    )
    p.add_argument("src", help="a dataset folder written by `goalrl data generate`")
    p.add_argument("--out", required=True, help="output folder (new or empty)")
    p.add_argument("--elevation", type=float, default=12.0,
                   help="camera elevation above the horizontal, degrees (default: 12, the "
                        "generator's)")
    p.add_argument("--window", type=float, default=None,
                   help="metres seen across the image at the tower's centre, the same for every "
                        "scene (default: None, the generator's fixed field of view)")
    p.add_argument("--azimuth", type=float, default=0.0,
                   help="where the camera stands around the tower, degrees counter-clockwise seen "
                        "from above: 0 the front (on -y), 90 the side (on +x, looking along -x, "
                        "image right = +y) (default: 0)")
    p.add_argument("--own-scale", action="store_true",
                   help="each scene at its own row's pixels_per_metre (rescaled to --image-size) "
                        "instead of one window for every scene: a group-camera dataset's group "
                        "scale (not with --window)")
    p.add_argument("--image-size", type=int, default=128, help="image side, px (default: 128)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default: 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_view)


def run_generate(args: argparse.Namespace) -> int:
    from goalrl.towers.sampling import SCENE_GROUPS
    from goalrl.towers.writer import GenerateConfig, generate

    config = config_from_args(GenerateConfig, args, groups=tuple(args.groups or SCENE_GROUPS))
    report = generate(args.out, config, args.workers, args.executor, progress=not args.no_progress)
    print(f"{report.root}: {report.built} scenes built, {report.resumed} already there")
    print(json.dumps(report.summary["groups"], indent=1))
    return 0


def run_view(args: argparse.Namespace) -> int:
    from goalrl.towers.views import View, render_view

    view = View(elevation_deg=args.elevation, window_m=args.window, azimuth_deg=args.azimuth,
                own_scale=args.own_scale)
    n = render_view(args.src, args.out, view, args.image_size, args.workers,
                    progress=not args.no_progress)
    print(f"{args.out}: {n} scenes drawn from view {view.name} at {args.image_size} px")
    return 0
