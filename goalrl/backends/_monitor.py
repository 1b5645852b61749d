"""Shared label logic of the simulating backends: tau, displacements, and the early-exit rule.

The paper's label: simulate ``seconds`` at ``hz``; the scene is unstable iff some block's centre
moved more than ``tau`` between t = 0 and t = T. Early exit stops as soon as the label is known:

* "moved":   a block's displacement already exceeds tau (towers that fall do not climb back).
* "at_rest": after ``REST_MIN_TIME``, over the last ``REST_WINDOW`` seconds either every block's
             fastest point stayed slower than ``REST_SPEED`` (relative to the smallest block
             dimension), or the scene only swayed (slower than ``SWAY_SPEED``, within
             ``SWAY_DISP`` x tau) and is now both slower and closer to its start than at the
             window's start, which a topple never is (its speed and displacement only grow);
             the current displacements then decide the label.
* "settled": with ``settle``, a block passing tau does not stop the run; it stops once every
             block is at rest again (the rule above), at the final state a full run would end in.

docs/stability.md gives the calibration of every constant below and the benchmark evidence that the
early-exit label equals the full-run label.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from goalrl.backends.base import StabilityResult
from goalrl.scene import Scene

TAU_RELATIVE = 0.1  # tau in units of the scene's smallest block dimension (1 m blocks: 0.1 m)
REST_SPEED = 0.02  # 1/s: "at rest" speed, in smallest block dimensions per second
REST_WINDOW = 0.25  # s: how long everything must stay at rest before the label is final
SWAY_SPEED = 0.08  # 1/s: a sway slower than this (smallest block dimensions per second) ...
SWAY_DISP = 0.25  # ... within this fraction of tau, slowing and returning, is a stable tower
REST_MIN_TIME = 0.3  # s: never call a scene at rest before this (slow knife-edge starts)
CHECK_PERIOD = 0.02  # s: how often the simulating backends look at the scene


def default_tau(scene: Scene) -> float:
    """tau (m) for a scene: ``TAU_RELATIVE`` times its smallest block dimension."""
    return TAU_RELATIVE * scene_scale(scene)


def scene_scale(scene: Scene) -> float:
    """The scene's smallest block dimension (m); 1.0 for an empty scene."""
    return float(scene.sizes.min()) if len(scene) else 1.0


def check_every(hz: int) -> int:
    """Simulation steps between two looks at the scene (at least 1)."""
    return max(1, round(CHECK_PERIOD * hz))


def validate_run_args(seconds: float, hz: int, tau: float | None) -> None:
    """Raise ValueError for a non-positive duration, rate or threshold."""
    if not seconds > 0:
        raise ValueError(f"seconds must be positive, got {seconds}")
    if not (isinstance(hz, int) and hz > 0):
        raise ValueError(f"hz must be a positive integer, got {hz!r}")
    if tau is not None and not tau > 0:
        raise ValueError(f"tau must be positive, got {tau}")


@dataclass
class Monitor:
    """Watches one simulation; ``observe`` returns a stop reason once the label is known.

    initial: block centres at t = 0, shape (N, 3) (or (N, 2) for planar engines), m.
    half_diag: half the diagonal of each block, shape (N,), m (turns angular speed into the speed
    of the block's fastest corner). rest_speed, sway_speed: m/s (see the module constants).
    """

    initial: np.ndarray
    half_diag: np.ndarray
    tau: float
    rest_speed: float
    sway_speed: float
    early_exit: bool
    settle: bool = False
    history: list[tuple[float, float, float]] = field(default_factory=list)  # (t, speed, disp)
    displacements: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def for_scene(cls, scene: Scene, tau: float, early_exit: bool, settle: bool = False) -> Monitor:
        half_diag = 0.5 * np.linalg.norm(scene.sizes, axis=1)
        scale = scene_scale(scene)
        return cls(scene.centers, half_diag, tau, REST_SPEED * scale, SWAY_SPEED * scale, early_exit,
                   settle)

    def observe(self, t: float, centers: np.ndarray, lin: np.ndarray, ang: np.ndarray) -> str | None:
        """Record the state at time ``t`` (s); centres m, lin / ang speeds (N,) m/s, rad/s."""
        self.displacements = np.linalg.norm(centers - self.initial, axis=1)
        if not self.early_exit:
            return None
        disp = float(self.displacements.max(initial=0.0))
        moved = disp > self.tau
        if moved and not self.settle:
            return "moved"
        self.history.append((t, float((lin + ang * self.half_diag).max(initial=0.0)), disp))
        while t - self.history[1 if len(self.history) > 1 else 0][0] >= REST_WINDOW - 1e-9:
            self.history.pop(0)
        if t < REST_MIN_TIME or t - self.history[0][0] < REST_WINDOW - 1e-9:
            return None
        if not self._resting():
            return None
        return "settled" if moved else "at_rest"

    def _resting(self) -> bool:
        """Still for the whole window, or a small sway that is dying out (not a slow topple)."""
        speeds = [h[1] for h in self.history]
        if max(speeds) < self.rest_speed:
            return True
        disps = [h[2] for h in self.history]
        small = max(speeds) < self.sway_speed and max(disps) < SWAY_DISP * self.tau
        return small and speeds[-1] < speeds[0] and disps[-1] < disps[0]

    def result(self, steps: int, reason: str, extra: dict[str, object]) -> StabilityResult:
        """The StabilityResult for the displacements seen last."""
        d = self.displacements
        m = float(d.max(initial=0.0))
        return StabilityResult(m <= self.tau, m, d.copy(), steps, reason, self.tau, dict(extra))


def empty_result(tau: float | None) -> StabilityResult:
    """The result for a scene with no blocks: stable, nothing moved."""
    t = 1.0 * TAU_RELATIVE if tau is None else tau
    return StabilityResult(True, 0.0, np.zeros(0), 0, "empty", t, {})
