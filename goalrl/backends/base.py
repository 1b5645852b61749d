"""The backend protocol every physics engine implements, its result type, and the registry."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from goalrl.scene import Scene

DEFAULT_SECONDS = 2.0  # s: the paper's simulated time
DEFAULT_HZ = 1000  # Hz: the paper's simulation rate


@dataclass(frozen=True)
class StabilityResult:
    """Outcome of a stability check.

    stable:           the paper's label: no block moved more than ``tau``.
    max_displacement: largest block-centre displacement (m); 0 for analytic backends.
    displacements:    per-block displacement, shape (N,), float64 m.
    steps:            simulation steps run (0 for analytic backends).
    stop_reason:      why it stopped: "full_run", "moved" (early exit: a block passed tau),
                      "at_rest" (early exit: every block asleep / at rest), "analytic", "empty".
    tau:              threshold used (m).
    extra:            backend-specific details (e.g. which analytic rule decided).
    """

    stable: bool
    max_displacement: float
    displacements: np.ndarray
    steps: int
    stop_reason: str
    tau: float
    extra: dict[str, Any] = field(default_factory=dict, compare=False)


@runtime_checkable
class Backend(Protocol):
    """A physics engine that can label a scene stable or unstable."""

    name: str

    def check_stability(
        self,
        scene: Scene,
        seconds: float = DEFAULT_SECONDS,
        hz: int = DEFAULT_HZ,
        tau: float | None = None,
        early_exit: bool = True,
    ) -> StabilityResult: ...

    def close(self) -> None: ...


_REGISTRY: dict[str, Callable[..., Backend]] = {}


def register_backend(name: str) -> Callable[[Callable[..., Backend]], Callable[..., Backend]]:
    """Class decorator: make a backend available to ``make_backend(name)``."""

    def deco(factory: Callable[..., Backend]) -> Callable[..., Backend]:
        _REGISTRY[name] = factory
        return factory

    return deco


def available_backends() -> list[str]:
    """Names accepted by ``make_backend``."""
    _load_builtin()
    return sorted(_REGISTRY)


def make_backend(name: str, **options: Any) -> Backend:
    """Create a backend by name ("grid", "pymunk", "pybullet"); options go to its constructor."""
    _load_builtin()
    if name not in _REGISTRY:
        raise ValueError(f"unknown backend {name!r}; choose one of {', '.join(sorted(_REGISTRY))}")
    return _REGISTRY[name](**options)


def _load_builtin() -> None:
    # Imported lazily so that `import goalrl` does not pull in pybullet or pymunk.
    import importlib

    for mod in ("grid", "pymunk2d", "pybullet3d"):
        importlib.import_module(f"goalrl.backends.{mod}")
