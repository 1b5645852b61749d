"""Tower data: sampling per scene group, rendering, scene jobs, executors, the writer, the layout.

``from goalrl.towers import SCENE_GROUPS, sample_tower`` is the public entry (DESIGN.md); the names
load on first use, so importing a submodule (``goalrl.towers.layout``) stays light.
"""

from __future__ import annotations

from typing import Any

__all__ = ["GENERATORS", "SCENE_GROUPS", "parse_group", "sample_tower"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from goalrl.towers import sampling

        return getattr(sampling, name)
    raise AttributeError(f"module 'goalrl.towers' has no attribute {name!r}")
