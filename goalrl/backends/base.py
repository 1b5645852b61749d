"""The backend protocol every physics engine implements, its result type, and the registry."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from goalrl.core.registry import Registry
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
                      "at_rest" (early exit: every block asleep / at rest), "settled" (``settle``:
                      a block passed tau, then every block came to rest), "analytic", "empty".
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
        settle: bool = False,
    ) -> StabilityResult:
        """Label ``scene``. ``settle`` (with ``early_exit``): a block passing tau does not stop the
        run; it goes on until every block is at rest again, so the final poses are those a full
        run ends with, sooner (the label is the same). A backend written before ``settle`` may lack
        it: dataset generation then simulates a kept unstable tower again in full."""
        ...

    def close(self) -> None: ...


# Built-ins are imported on first use, so listing names (``goalrl --help``) loads no engine.
BACKENDS: Registry[Callable[..., Backend]] = Registry("backend", {
    "grid": "goalrl.backends.grid:GridBackend",
    "pymunk": "goalrl.backends.pymunk2d:PymunkBackend",
    "pybullet": "goalrl.backends.pybullet3d:PyBulletBackend",
    "mujoco": "goalrl.backends.mujoco3d:MuJoCoBackend",
})


def register_backend(name: str) -> Callable[[Callable[..., Backend]], Callable[..., Backend]]:
    """Class decorator: make a backend available to ``make_backend(name)`` and ``--backend name``."""
    return BACKENDS.register(name)


def available_backends() -> list[str]:
    """Names accepted by ``make_backend``."""
    return BACKENDS.names()


def make_backend(name: str, **options: Any) -> Backend:
    """Create a backend by name ("grid", "pymunk", "pybullet", "mujoco"); options go to its constructor."""
    return BACKENDS.get(name)(**options)
