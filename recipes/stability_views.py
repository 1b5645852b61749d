"""Camera views (ours): intra-group accuracy on the same towers drawn from other front cameras.

The intra-group table's 3D cells are far under the paper's. Two things about our camera could be
why: at one scale for all groups (the fixed camera, 38 m across the image) a 4-block tower is
about 10 px of a 128 px image, and at 12 degrees of elevation a front camera sees little depth.
This recipe generates the intra-group data of ``--groups`` (the same towers as the shared paper
dataset: same generator, seed and render size), draws it again from each of ``--views``
(``goalrl.towers.views``: an elevation and a fixed metric window, the same for every group, no
physics rerun), and trains one model per (view, group) exactly as the intra-group recipe does.
The table puts each view's accuracy beside the paper's intra-group number, the group's front-view
ceiling at the generator's camera and its majority baseline.

    python recipes/stability_views.py --scale smoke|default|paper [--groups A,B] [--views e12-full,e30-w16m]
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import time
from pathlib import Path

from goalrl.core.results import Row, write_results
from goalrl.experiments.front_view import ceiling_percent, front_view_ceilings
from goalrl.experiments.stability_data import generate_dataset
from goalrl.experiments.stability_recipes import (
    PAPER_INTRA,
    Scale,
    Spec,
    fingerprint_args,
    fingerprints,
    generator_suffix,
    paper_value,
    percent,
    recipe_config,
    scale_of,
    stability_parser,
    train_many,
)
from goalrl.towers.layout import index_path, read_index
from goalrl.towers.sampling import SCENE_GROUPS
from goalrl.towers.views import View, render_view

NAME = "stability_views"
GROUPS = ("4B-3D-Uni", "6B-3D-Uni", "10B-3D-Uni", "4B-2D-NonUni", "6B-2D-NonUni")
VIEWS = ("e12-full", "e12-w16m", "e30-w16m", "e50-w16m")


def main(argv: list[str] | None = None) -> int:
    args = fingerprint_args(_parser().parse_args(argv))
    groups, views = _groups(args.groups), _views(args.views)
    scale = scale_of(args)
    start = time.perf_counter()
    data = _ensure_data(args, scale, groups)
    reports, in_view, models = {}, {}, {}
    for view in views:
        drawn = _draw(args, data, view, scale.render_size)
        specs = [Spec(f"{view.name}/{g}", [g], [g], scale.intra_epochs) for g in groups]
        trained = train_many(args, drawn, NAME, specs)
        reports[view.name] = dict(zip(groups, trained, strict=True))
        if args.fingerprint:
            models.update(fingerprints([s.run_name for s in specs], trained))
        in_view[view.name] = _in_view(drawn, groups)
    ceilings = front_view_ceilings(data, groups, args.runs, workers=args.workers,
                                   executor=args.executor, reuse=not args.fingerprint)
    rows = [_row(group, views, reports, ceilings) for group in groups]
    write_results(
        NAME, rows, title="Camera views (ours): intra-group accuracy (%) of the same towers "
                          "drawn from other front cameras",
        config={**recipe_config(args, scale, data), "groups": list(groups),
                "views": [v.name for v in views]},
        wall_time_s=time.perf_counter() - start, notes=_notes(scale), out_dir=args.results,
        extra={"in_view": in_view, "front_view": ceilings,
               "reports": {v: {g: _slim(r) for g, r in by.items()} for v, by in reports.items()},
               **({"fingerprint": models} if args.fingerprint else {})},
    )
    return 0


def _parser() -> argparse.ArgumentParser:
    p = stability_parser(__doc__.splitlines()[0])
    p.add_argument("--groups", default=",".join(GROUPS), metavar="A,B",
                   help=f"scene groups (default: {','.join(GROUPS)})")
    p.add_argument("--views", default=",".join(VIEWS), metavar="V,W",
                   help="views by name: e<elevation deg>-full (the generator's field of view) or "
                        f"e<elevation deg>-w<window m>m (default: {','.join(VIEWS)})")
    return p


def _groups(text: str) -> tuple[str, ...]:
    groups = tuple(g for g in text.split(",") if g)
    unknown = [g for g in groups if g not in SCENE_GROUPS]
    if not groups or unknown:
        raise SystemExit(f"stability_views: error: unknown scene group(s) {', '.join(unknown) or '(none)'};"
                         f" choose from {', '.join(SCENE_GROUPS)}")
    return groups


def _views(text: str) -> list[View]:
    try:
        return [View.from_name(name) for name in text.split(",") if name]
    except ValueError as exc:
        raise SystemExit(f"stability_views: error: {exc}") from None


def _ensure_data(args: argparse.Namespace, scale: Scale, groups: tuple[str, ...]) -> Path:
    """``--data`` as it is, or the groups' own dataset (the paper dataset's towers: scene ``i`` of
    group ``g`` comes from the same seed whatever the other groups)."""
    if args.data is not None:
        return Path(args.data)
    key = hashlib.sha256(",".join(groups).encode()).hexdigest()[:8]
    name = f"stability-views-{args.scale}-n{scale.per_group}-s{args.seed}-{key}{generator_suffix(args)}"
    out = Path(args.data_root) / name
    if not index_path(out).is_file():
        generate_dataset(out, scale.per_group, scale.render_size, args.seed, args.workers,
                         groups=groups, executor=args.executor, progress=not args.no_progress,
                         generator=args.generator, fingerprint=args.fingerprint)
    return out


def _draw(args: argparse.Namespace, data: Path, view: View, size: int) -> Path:
    out = Path(args.data_root) / "views" / f"{data.name}-{view.name}-{size}px"
    render_view(data, out, view, size, workers=args.workers, progress=not args.no_progress)
    return out


def _in_view(data: Path, groups: tuple[str, ...]) -> dict[str, float]:
    """Per group, the share of scenes whose tower stays off the image border."""
    rows = read_index(data)
    return {g: round(sum(r["in_view"] for r in rows if r["group"] == g)
                     / max(1, sum(r["group"] == g for r in rows)), 4) for g in groups}


def _row(group: str, views: list[View], reports: dict, ceilings: dict) -> Row:
    ours: dict[str, float | None] = {_column(v): percent(reports[v.name][group]["accuracy"])
                                     for v in views}
    first = reports[views[0].name][group]
    ours["front-view ceiling"] = ceiling_percent(ceilings, group)
    ours["majority"] = percent(first["majority_baseline_per_group"][group])
    return Row(group, ours, {"intra-group": paper_value(PAPER_INTRA, group)})


def _column(view: View) -> str:
    """A view's column: the generator's own camera is the intra-group recipe's setting."""
    return "intra-group" if view == View() else view.name


def _notes(scale: Scale) -> str:
    return (
        f"One {scale.image_size} px model per view and group, trained from scratch on "
        f"{scale.per_group // 2} scenes/group for {scale.intra_epochs} epochs and tested on the "
        f"other {scale.per_group - scale.per_group // 2}, as in the intra-group recipe; every view "
        f"is drawn at {scale.render_size} px from the same scenes (same labels, same split). "
        "'intra-group (ours)' is view e12-full, the generator's fixed camera (38 m across the "
        "image at the tower; it reproduces the tables' images byte for byte), trained as the "
        "intra-group recipe trains. Other views: e<elevation, degrees>-full = the generator's "
        "field of view from another elevation, "
        "e<elevation>-w<window>m = a window of that many metres across, the same for every "
        "group (one scale), centred on each tower like the generator's camera. Extra 'in_view' "
        "gives per view and group the share of towers not cut by the image border. "
        "'front-view ceiling' (3D groups) is measured at the generator's camera (see the "
        "intra-group notes); a raised camera can beat it. 'intra-group (paper)' is the "
        "paper's intra-group accuracy (800 px, its own camera, a fine-tuned VGG); the paper has "
        "no view study."
    )


def _slim(report: dict) -> dict:
    keep = ("accuracy", "n", "train_time_s", "history")
    return {k: report[k] for k in keep if k in report}


if __name__ == "__main__":
    sys.exit(main())
