"""grid backend: analytic static stability of axis-aligned scenes, no simulation.

The support rule decides trees of blocks (each resting on one body); a static-equilibrium LP with
friction decides bridges, multi-support and side-contact cases (goalrl.backends._analytic). Blocks
must be axis-aligned (yaw a multiple of 90 degrees). Nothing moves, so ``displacements`` are zeros,
``steps`` is 0 and ``stop_reason`` is "analytic"; ``extra["rule"]`` says which test decided and
``extra["failing_blocks"]`` lists blocks whose support rule failed.
"""

from __future__ import annotations

import numpy as np

from goalrl.backends._analytic import decide
from goalrl.backends._contacts import boxes_of, find_contacts
from goalrl.backends._monitor import default_tau, empty_result, scene_scale, validate_run_args
from goalrl.backends.base import DEFAULT_HZ, DEFAULT_SECONDS, StabilityResult, register_backend
from goalrl.scene import Scene

CONTACT_TOL = 1e-3  # relative to the smallest block dimension: faces this close touch


def analytic_stable(scene: Scene, validate: bool = True) -> tuple[bool, str, tuple[int, ...]]:
    """(stable, rule, failing blocks) for ``scene``; the fast entry point for environments.

    ``validate=False`` skips ``Scene.validate`` (the caller guarantees a valid scene).
    """
    if not len(scene):
        return True, "empty", ()
    if validate:
        scene.validate()
    boxes = boxes_of(scene)
    scale = scene_scale(scene)
    contacts = find_contacts(boxes, CONTACT_TOL * scale)
    v = decide(boxes, contacts, scale, planar=scene.is_single_layer())
    return v.stable, v.rule, v.failing


@register_backend("grid")
class GridBackend:
    """Analytic stability (support rule + friction LP); ``seconds``/``hz`` are accepted and unused."""

    name = "grid"

    def check_stability(
        self,
        scene: Scene,
        seconds: float = DEFAULT_SECONDS,
        hz: int = DEFAULT_HZ,
        tau: float | None = None,
        early_exit: bool = True,
    ) -> StabilityResult:
        """Label ``scene`` by static equilibrium; see the module docstring for the result fields."""
        validate_run_args(seconds, hz, tau)
        if not len(scene):
            return empty_result(tau)
        stable, rule, failing = analytic_stable(scene)
        t = default_tau(scene) if tau is None else tau
        extra = {"rule": rule, "failing_blocks": list(failing)}
        return StabilityResult(stable, 0.0, np.zeros(len(scene)), 0, "analytic", t, extra)

    def close(self) -> None:
        """Nothing to release."""
