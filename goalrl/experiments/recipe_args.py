"""Every recipe's options as one typed value: ``RecipeArgs``, parsed by ``parse_recipe`` from the
one recipe parser (``goalrl.experiments.parser``), so library functions never see an argparse
``Namespace``; and the checks of flags several recipes share (the message names the recipe)."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from goalrl.towers.jobs import DEFAULT_CAMERA
from goalrl.towers.sampling import DEFAULT_GENERATOR, SCENE_GROUPS


@dataclass(frozen=True)
class RecipeArgs:
    """The kit's flags, typed, and the recipe's own flags in ``options`` (read as attributes:
    ``args.blocks`` is ``args.options["blocks"]``). Defaults are the parser's."""

    scale: str = "default"
    runs: Path = Path("runs")
    results: Path = Path("results")
    executor: str = "local"
    workers: int = 1
    no_progress: bool = False
    fingerprint: bool = False
    seeds: int = 3
    reuse_only: bool = False
    seed: int = 0
    model: str = "vgg"
    threads: int = 1
    reuse: bool = False
    data_root: Path = Path("data")
    data: Path | None = None
    per_group: int | None = None
    epochs: int | None = None
    generator: str = DEFAULT_GENERATOR
    camera: str = DEFAULT_CAMERA
    natural_data: Path | None = None
    no_natural: bool = False
    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __getattr__(self, name: str) -> Any:
        try:
            options = object.__getattribute__(self, "options")
        except AttributeError:  # not built yet (copy, pickle)
            raise AttributeError(name) from None
        if name in options:
            return options[name]
        raise AttributeError(f"{type(self).__name__} has no option {name!r}")

    def replace(self, **changes: Any) -> RecipeArgs:
        """A copy with ``changes`` (kit fields or the recipe's own options)."""
        kit = {k: v for k, v in changes.items() if k in KIT_FIELDS}
        own = {k: v for k, v in changes.items() if k not in KIT_FIELDS}
        return dataclasses.replace(self, **kit, options={**self.options, **own})

    def marks(self) -> dict[str, Any]:
        """What a results file's config says about the run's kind: ``{"fingerprint": True}``
        for a ``--fingerprint`` replay, else nothing."""
        return {"fingerprint": True} if self.fingerprint else {}

    @property
    def progress(self) -> bool:
        """Progress bars: on unless ``--no-progress``."""
        return not self.no_progress


KIT_FIELDS = frozenset(f.name for f in dataclasses.fields(RecipeArgs)) - {"options"}


def parse_recipe(parser: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> RecipeArgs:
    """Parse ``argv`` with a recipe's parser into ``RecipeArgs``."""
    given = vars(parser.parse_args(argv))
    return RecipeArgs(**{k: v for k, v in given.items() if k in KIT_FIELDS},
                      options={k: v for k, v in given.items() if k not in KIT_FIELDS})


def parse_groups(text: str, recipe: str) -> tuple[str, ...]:
    """``A,B`` -> the scene groups, in order; SystemExit with one line naming the unknown ones."""
    groups = tuple(g for g in text.split(",") if g)
    unknown = [g for g in groups if g not in SCENE_GROUPS]
    if not groups or unknown:
        raise SystemExit(f"{recipe}: error: unknown scene group(s) {', '.join(unknown) or '(none)'};"
                         f" choose from {', '.join(SCENE_GROUPS)}")
    return groups
