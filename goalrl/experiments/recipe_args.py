"""Checks of recipe flags that several recipes share (the message names the recipe)."""

from __future__ import annotations

from goalrl.towers.sampling import SCENE_GROUPS


def parse_groups(text: str, recipe: str) -> tuple[str, ...]:
    """``A,B`` -> the scene groups, in order; SystemExit with one line naming the unknown ones."""
    groups = tuple(g for g in text.split(",") if g)
    unknown = [g for g in groups if g not in SCENE_GROUPS]
    if not groups or unknown:
        raise SystemExit(f"{recipe}: error: unknown scene group(s) {', '.join(unknown) or '(none)'};"
                         f" choose from {', '.join(SCENE_GROUPS)}")
    return groups
