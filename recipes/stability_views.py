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

import sys
from pathlib import Path

from goalrl.experiments.recipe_args import parse_groups, parse_recipe
from goalrl.experiments.stability import (
    Scale,
    Spec,
    column_row,
    draw_view,
    fingerprints,
    prepare,
    slim,
    stability_parser,
    train_many,
)
from goalrl.towers.layout import read_index
from goalrl.towers.views import View

NAME = "stability_views"
GROUPS = ("4B-3D-Uni", "6B-3D-Uni", "10B-3D-Uni", "4B-2D-NonUni", "6B-2D-NonUni")
VIEWS = ("e12-full", "e12-w16m", "e30-w16m", "e50-w16m")


def main(argv: list[str] | None = None) -> int:
    p = stability_parser(__doc__.splitlines()[0])
    p.add_argument("--groups", default=",".join(GROUPS), metavar="A,B",
                   help=f"scene groups (default: {','.join(GROUPS)})")
    p.add_argument("--views", default=",".join(VIEWS), metavar="V,W",
                   help="views by name: e<elevation deg>-full (the generator's field of view) or "
                        f"e<elevation deg>-w<window m>m (default: {','.join(VIEWS)})")
    args = parse_recipe(p, argv)
    groups, views = parse_groups(args.groups, NAME), _views(args.views)
    setup = prepare(args, groups=groups, stem="stability-views")
    args, scale = setup.args, setup.scale
    reports, in_view, models = {}, {}, {}
    for view in views:
        drawn = draw_view(args, setup.data, view, scale.render_size)
        specs = [Spec(f"{view.name}/{g}", [g], [g], scale.intra_epochs) for g in groups]
        trained = train_many(args, drawn, NAME, specs)
        reports[view.name] = dict(zip(groups, trained, strict=True))
        if args.fingerprint:
            models.update(fingerprints([s.run_name for s in specs], trained))
        in_view[view.name] = _in_view(drawn, groups)
    ceilings = setup.ceilings(groups)
    rows = [column_row(g, {_column(v): reports[v.name][g] for v in views}, ceilings) for g in groups]
    setup.write(
        NAME, rows, title="Camera views (ours): intra-group accuracy (%) of the same towers "
                          "drawn from other front cameras",
        notes=_notes(scale), groups=list(groups), views=[v.name for v in views],
        extra={"in_view": in_view, "front_view": ceilings,
               "reports": {v: {g: slim(r) for g, r in by.items()} for v, by in reports.items()},
               **({"fingerprint": models} if args.fingerprint else {})},
    )
    return 0


def _views(text: str) -> list[View]:
    try:
        return [View.from_name(name) for name in text.split(",") if name]
    except ValueError as exc:
        raise SystemExit(f"{NAME}: error: {exc}") from None


def _in_view(data: Path, groups: tuple[str, ...]) -> dict[str, float]:
    """Per group, the share of scenes whose tower stays off the image border."""
    rows = read_index(data)
    return {g: round(sum(r["in_view"] for r in rows if r["group"] == g)
                     / max(1, sum(r["group"] == g for r in rows)), 4) for g in groups}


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
        "image at the tower; it reproduces the fixed-camera tables' images byte for byte, not "
        "the group camera's), trained as the "
        "intra-group recipe trains. Other views: e<elevation, degrees>-full = the generator's "
        "field of view from another elevation, "
        "e<elevation>-w<window>m = a window of that many metres across, the same for every "
        "group (one scale), centred on each tower like the generator's camera. Extra 'in_view' "
        "gives per view and group the share of towers not cut by the image border. "
        "'front-view ceiling' (3D groups) is measured at the generator's camera: 100 % minus "
        "the share of test scenes that fall only in depth (see the intra-group notes). It is no "
        "bound: every camera here shows some depth, and a model can beat it. 'intra-group (paper)' is the "
        "paper's intra-group accuracy (800 px, its own camera, a fine-tuned VGG); the paper has "
        "no view study."
    )


if __name__ == "__main__":
    sys.exit(main())
