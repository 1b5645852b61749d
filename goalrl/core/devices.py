"""The ``--device`` option of every training config: ``auto`` (cuda when available), ``cpu``, ``cuda``.

``check_device`` is torch-free (configs validate at parse time); ``resolve_device`` imports torch.
"""

from __future__ import annotations

from typing import Any

DEVICES = ("auto", "cpu", "cuda")


def check_device(name: str) -> str:
    """Return ``name`` when it is one of ``DEVICES``; ValueError naming the choices otherwise."""
    if name not in DEVICES:
        raise ValueError(f"unknown device {name!r}; choose one of {', '.join(DEVICES)}")
    return name


def resolve_device(name: str) -> Any:
    """The ``torch.device`` of ``name``: ``auto`` is cuda when a GPU is visible, else cpu."""
    import torch

    if check_device(name) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' asked for, but torch sees no CUDA GPU; use --device cpu or auto")
    return torch.device(name)
