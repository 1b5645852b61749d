"""Two views (ours): intra-group accuracy of a model that reads each tower's front image and a side view.

In the 3D groups 30-55 % of the unstable towers fall only in depth (the front-view ceiling), which
one front image can hardly show. This recipe draws the shared dataset's scenes again from the side
(``goalrl.towers.views.View.side()``: the dataset's own camera turned 90 degrees about the vertical
through each tower's centre, onto +x, looking along -x; each scene at its own row's scale, so a
group-camera dataset's side view has the group's scale, and at the same elevation: an image row is
the same height in both views; same labels, no physics rerun). For each of ``--groups`` it then
trains intra-group, as the intra-group recipe does (train and test on the group's split, its
epochs and sizes), a front-only model and a front + side model (the two images stacked as 6
input channels, ``goalrl.vision.train``), and puts both beside the paper's intra-group number,
the front-view ceiling and the majority baseline.

    python recipes/stability_two_views.py --scale smoke|default|paper [--groups A,B]
"""

from __future__ import annotations

import sys
from pathlib import Path

from goalrl.core.paper import INTRA, stability_value
from goalrl.core.results import Row
from goalrl.experiments.front_view import ceiling_percent
from goalrl.experiments.recipe_args import parse_groups, parse_recipe
from goalrl.experiments.stability import (
    Scale,
    Spec,
    draw_view,
    fingerprint_extra,
    percent,
    prepare,
    slim,
    stability_parser,
    train_many,
)
from goalrl.towers.layout import read_index
from goalrl.towers.views import View

NAME = "stability_two_views"
GROUPS = ("4B-3D-Uni", "4B-3D-NonUni", "6B-3D-Uni", "6B-3D-NonUni")
BOTH, FRONT = "front + side", "intra-group"  # the columns: two views, the front view alone


def main(argv: list[str] | None = None) -> int:
    p = stability_parser(__doc__.splitlines()[0])
    p.add_argument("--groups", default=",".join(GROUPS), metavar="A,B",
                   help=f"scene groups (default: {','.join(GROUPS)})")
    args = parse_recipe(p, argv)
    groups = parse_groups(args.groups, NAME)
    setup = prepare(args)  # the shared 16-group dataset of the scale
    args, scale = setup.args, setup.scale
    view = View.side()
    side = draw_view(args, setup.data, view, scale.render_size)
    specs = ([Spec(f"front/{g}", [g], [g], scale.intra_epochs) for g in groups]
             + [Spec(f"front-side/{g}", [g], [g], scale.intra_epochs, side_data=side) for g in groups])
    trained = train_many(args, setup.data, NAME, specs)
    front = dict(zip(groups, trained[:len(groups)], strict=True))
    both = dict(zip(groups, trained[len(groups):], strict=True))
    ceilings = setup.ceilings(groups)
    rows = []
    for g in groups:
        ours = {BOTH: percent(both[g]["accuracy"]), FRONT: percent(front[g]["accuracy"]),
                "front-view ceiling": ceiling_percent(ceilings, g),
                "majority": percent(front[g]["majority_baseline_per_group"][g])}
        rows.append(Row(g, ours, {FRONT: stability_value(INTRA, g)}))
        print(f"{g}: front + side {ours[BOTH]:.1f}%, front only {ours[FRONT]:.1f}%")
    setup.write(
        NAME, rows, title="Two views (ours): intra-group accuracy (%) of a model reading the front "
                          "image and a side view at the same scale",
        notes=_notes(scale), groups=list(groups), view=view.name, side_data=str(side),
        extra={"front_only": {g: percent(r["accuracy"]) for g, r in front.items()},
               "two_views": {g: percent(r["accuracy"]) for g, r in both.items()},
               "side_in_view": _in_view(side, groups), "front_view": ceilings,
               "reports": {"front": {g: slim(r) for g, r in front.items()},
                           "front+side": {g: slim(r) for g, r in both.items()}},
               **fingerprint_extra(args, [s.run_name for s in specs], trained)},
    )
    return 0


def _in_view(data: Path, groups: tuple[str, ...]) -> dict[str, float]:
    """Per group, the share of scenes whose tower stays off the side image's border."""
    rows = read_index(data)
    return {g: round(sum(r["in_view"] for r in rows if r["group"] == g)
                     / max(1, sum(r["group"] == g for r in rows)), 4) for g in groups}


def _notes(scale: Scale) -> str:
    return (
        f"Ours: two {scale.image_size} px models per group, trained from scratch on "
        f"{scale.per_group // 2} scenes/group for {scale.intra_epochs} epochs and tested on the "
        f"other {scale.per_group - scale.per_group // 2}, as in the intra-group recipe, on the "
        "shared dataset. 'front + side (ours)' reads each scene's front image and its side view "
        "stacked as 6 input channels; 'intra-group (ours)' is the front image alone, trained as "
        "the intra-group recipe trains it (the same config, data and seed: the same model). The "
        f"side view (view e12-own-a90, drawn at {scale.render_size} px from the same scenes, same "
        "labels and split, no physics rerun) is the dataset's own camera turned 90 degrees about "
        "the vertical through each tower's centre (on +x, looking along -x; image right = +y), at "
        "each scene's own scale (a group-camera dataset: the group's) and the same 12 degree "
        "elevation, so an image row is the same height in both images and a fall in depth shows "
        "in the side image's columns. Extra 'side_in_view' gives per group the share of towers "
        "the side image does not cut at its border. 'front-view ceiling' (3D groups) = 100 % "
        "minus the share of test scenes that fall only in depth; it is no bound (the front camera "
        "shows some depth), and a second view is one way past it. 'intra-group (paper)' is the "
        "paper's intra-group accuracy (one front image, 800 px, a fine-tuned VGG); the paper has "
        "no second view. 'majority' = always guessing the group's more common test label."
    )


if __name__ == "__main__":
    sys.exit(main())
