"""grid backend: analytic static stability of axis-aligned scenes, no simulation.

The support rule decides trees of blocks (each resting on one body); a static-equilibrium LP with
friction decides bridges, multi-support and side-contact cases (goalrl.backends._analytic). Blocks
must be axis-aligned (yaw a multiple of 90 degrees). Nothing moves, so ``displacements`` are zeros,
``steps`` is 0 and ``stop_reason`` is "analytic"; ``extra["rule"]`` says which test decided and
``extra["failing_blocks"]`` lists blocks whose support rule failed.
"""

from __future__ import annotations

import numpy as np

from goalrl.backends._analytic import decide, support_margins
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


def support_margin(scene: Scene) -> float | None:
    """Smallest distance (m) by which a carried centre of mass lies inside its support edge
    (negative: outside) when every block rests on exactly one body; None otherwise or when empty.

    A measure of how close a tower is to a knife edge (used by the benchmark and for analysis).
    """
    if not len(scene):
        return None
    boxes = boxes_of(scene)
    contacts = find_contacts(boxes, CONTACT_TOL * scene_scale(scene))
    vertical = [c for c in contacts if c.axis == 2]
    if sorted(c.b for c in vertical) != list(range(len(scene))):
        return None
    return float(support_margins(boxes, vertical).min())


@register_backend("grid")
class GridBackend:
    """Analytic stability (support rule + friction LP); ``seconds``/``hz`` are accepted and unused."""

    simulates = False  # analytic: no motion, no final poses

    name = "grid"

    def check_stability(
        self,
        scene: Scene,
        seconds: float = DEFAULT_SECONDS,
        hz: int = DEFAULT_HZ,
        tau: float | None = None,
        early_exit: bool = True,
        settle: bool = False,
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
