"""Resolution and training length (ours): intra-group accuracy of the same towers and camera, with
more pixels rendered, more pixels fed to the network, or more epochs.

The intra-group table trains a 64 px network on 128 px renders for 30 epochs. At the tables' one
camera scale a block's short side is about 3 px of a 128 px render and under 2 px of the network's
input, so the 3D cells could be short of pixels, not of information. This recipe tests that on
``--groups`` (the shared paper dataset's towers, drawn again by ``goalrl.towers.views`` at the
generator's own camera, no physics rerun) with ``--levers``, each one model per group, trained as
the intra-group recipe trains:

    tables       the scale's render and input sizes and epochs (the intra-group recipe's cell)
    epochs-x2    twice the epochs
    input-x2     a network input twice as wide (no downsampling at the paper scale: 128 px)
    render-x2    renders twice as wide, input as the tables
    render-x2-input-x2   both

The table puts each lever beside the paper's intra-group number, the group's front-view ceiling and
its majority baseline.

    python recipes/stability_resolution.py --scale smoke|default|paper [--groups A,B] [--levers tables,input-x2]
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from pathlib import Path

from goalrl.experiments.recipe_args import parse_groups, parse_recipe
from goalrl.experiments.stability import (
    FitCell,
    Scale,
    Setup,
    Spec,
    column_row,
    draw_view,
    fingerprint_extra,
    fit_cells,
    fit_config,
    prepare,
    slim,
    stability_parser,
)
from goalrl.towers.views import View

NAME = "stability_resolution"
GROUPS = ("4B-3D-Uni", "6B-3D-Uni")


@dataclass(frozen=True)
class Lever:
    """A change to the intra-group cell: render side, network input side and epochs, as factors."""

    name: str
    render: int = 1
    input: int = 1
    epochs: int = 1

    def column(self, scale: Scale) -> str:
        """The table column: the sizes and epochs this lever trains with at ``scale`` (the
        tables' own setting is the intra-group column, beside the paper's)."""
        if (self.render, self.input, self.epochs) == (1, 1, 1):
            return "intra-group"
        return (f"render {scale.render_size * self.render}, input {scale.image_size * self.input}"
                f", {scale.intra_epochs * self.epochs} ep")


LEVERS = {lever.name: lever for lever in (
    Lever("tables"), Lever("epochs-x2", epochs=2), Lever("input-x2", input=2),
    Lever("render-x2", render=2), Lever("render-x2-input-x2", render=2, input=2),
)}


def main(argv: list[str] | None = None) -> int:
    p = stability_parser(__doc__.splitlines()[0])
    p.add_argument("--groups", default=",".join(GROUPS), metavar="A,B",
                   help=f"scene groups (default: {','.join(GROUPS)})")
    p.add_argument("--levers", default=",".join(LEVERS), metavar="L,M",
                   help=f"levers, one model per group each (default: {','.join(LEVERS)})")
    args = parse_recipe(p, argv)
    groups, levers = parse_groups(args.groups, NAME), _levers(args.levers)
    setup = prepare(args, groups=groups, stem=NAME)
    args, scale = setup.args, setup.scale
    cells = [_cell(setup, _draw(setup, lever), lever, g) for lever in levers for g in groups]
    reports = fit_cells(args, cells)
    by_lever = {lev.name: dict(zip(groups, reports[i * len(groups):(i + 1) * len(groups)],
                                   strict=True)) for i, lev in enumerate(levers)}
    ceilings = setup.ceilings(groups)
    rows = [column_row(g, {lev.column(scale): by_lever[lev.name][g] for lev in levers}, ceilings)
            for g in groups]
    setup.write(
        NAME, rows, title="Resolution and epochs (ours): intra-group accuracy (%) of the same "
                          "towers and camera with more pixels or more epochs",
        notes=_notes(scale), groups=list(groups),
        levers={lev.name: lev.column(scale) for lev in levers},
        extra={"front_view": ceilings, "reports": {
            lev: {g: slim(r) for g, r in by.items()} for lev, by in by_lever.items()},
            **fingerprint_extra(args, [f"{lev.name}/{g}" for lev in levers for g in groups],
                                reports)},
    )
    return 0


def _levers(text: str) -> list[Lever]:
    names = [n for n in text.split(",") if n]
    unknown = [n for n in names if n not in LEVERS]
    if not names or unknown:
        raise SystemExit(f"{NAME}: error: unknown lever(s) {', '.join(unknown) or '(none)'}; "
                         f"choose from {', '.join(LEVERS)}")
    return [LEVERS[n] for n in names]


def _draw(setup: Setup, lever: Lever) -> Path:
    """The dataset itself at the scale's render size; else its redraw through the dataset's own
    camera (the fixed camera's field of view, or each row's own scale: the group camera)."""
    if lever.render == 1:
        return setup.data
    from goalrl.towers.layout import config_from, read_metadata

    camera = config_from(read_metadata(setup.data)).camera
    view = View() if camera == "fixed" else View(own_scale=True)
    return draw_view(setup.args, setup.data, view, setup.scale.render_size * lever.render)


def _cell(setup: Setup, data: Path, lever: Lever, group: str) -> FitCell:
    scale = setup.scale
    spec = Spec(f"{lever.name}/{group}", [group], [group], scale.intra_epochs * lever.epochs)
    config = fit_config(setup.args, data, NAME, spec)
    return FitCell(replace(config, image_size=scale.image_size * lever.input), setup.args.reuse,
                   setup.args.fingerprint)


def _notes(scale: Scale) -> str:
    return (
        f"One model per lever and group, trained from scratch on {scale.per_group // 2} "
        f"scenes/group and tested on the other {scale.per_group - scale.per_group // 2}, as in "
        f"the intra-group recipe; 'intra-group (ours)' is the tables' setting ({scale.render_size} "
        f"px renders, {scale.image_size} px input, {scale.intra_epochs} epochs), every other "
        "column names its render side (px), network input side (px) and epochs. All columns show the same towers from the generator's fixed camera "
        f"(one scale for every group); the {scale.render_size} px column is the dataset's own "
        "images, wider renders are drawn again by goalrl.towers.views (no physics rerun). "
        "'front-view ceiling' (3D groups) = 1 - depth-only failures / test scenes: what a "
        "reader that sees nothing of depth reaches. It is not a bound: a front image at 12 "
        "degrees shows some depth (results/views-data beats it). 'intra-group (paper)' is the "
        "paper's intra-group accuracy (its own camera, an ImageNet-pretrained VGG fine-tuned); "
        "the paper has no resolution study."
    )


if __name__ == "__main__":
    sys.exit(main())
