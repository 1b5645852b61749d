"""grid backend: analytic static stability of axis-aligned scenes, no simulation.

The support rule decides trees of blocks (each resting on one body); a static-equilibrium LP with
friction decides bridges, multi-support and side-contact cases (goalrl.backends._analytic). Blocks
must be axis-aligned (yaw a multiple of 90 degrees). Nothing moves, so ``displacements`` are zeros,
``steps`` is 0 and ``stop_reason`` is "analytic"; ``extra["rule"]`` says which test decided and
``extra["failing_blocks"]`` lists blocks whose support rule failed.
"""

from __future__ import annotations

import numpy as np

from goalrl.backends._analytic import decide, equilibrium_lp, support_margins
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


CLEAR_MARGIN = 0.1  # smallest block dimensions: how far inside every support edge a tree tower's
# carried centres of mass must lie for ``clearly_stable`` (docs/dataset.md, "The analytic
# pre-check": of the 51 986 trees among the 62 121 towers sampled for the paper-scale dataset, no
# unstable one had its carried centres more than about 0.02 inside)


def clearly_stable(scene: Scene, margin: float = CLEAR_MARGIN) -> bool:
    """Whether statics leave no doubt that ``scene`` stands: every block rests on exactly one body
    and every carried centre of mass lies at least ``margin`` smallest block dimensions inside its
    support (side contacts can only add support). False means "simulate it", not "falls".

    Used by dataset generation to skip simulating a tower that a slot designated unstable would
    reject anyway (``goalrl.towers.jobs``). There is no such rule for falls: pybullet stands trees
    whose carried centre lies up to 0.47 smallest block dimensions outside their support (blocks
    that jam or tip too slowly to pass tau in 2 s), so a fall is never called without simulating.
    """
    if not len(scene):
        return True
    inside = support_margin(scene)  # None: some block rests on no body or on several
    return inside is not None and inside >= margin * scene_scale(scene)


def contact_kind(scene: Scene) -> str:
    """How a scene's blocks touch: "side contact" (some block touches another side by side, where
    the equilibrium LP may hold it by friction pre-loaded sideways), "multi support" (some block
    rests on several bodies), "floating" (some block rests on nothing), else "tree" (every block
    on one body: the support rule is exact). "empty" for no blocks. For analysis and benchmarks."""
    if not len(scene):
        return "empty"
    contacts = find_contacts(boxes_of(scene), CONTACT_TOL * scene_scale(scene))
    if any(c.axis != 2 for c in contacts):
        return "side contact"
    supporters = np.bincount([c.b for c in contacts], minlength=len(scene))
    if (supporters == 0).any():
        return "floating"
    return "tree" if (supporters == 1).all() else "multi support"


def equilibrium_margin(scene: Scene, bound: float = 0.5, iterations: int = 24) -> float | None:
    """How far (m) from a knife edge a scene is by the equilibrium LP: the largest shrink of every
    contact region (on each side) that leaves forces in equilibrium, negative when the regions
    must grow by that much first; ``support_margin`` for trees without side contacts (where the
    two agree), else found by bisection to ``bound`` x 2^-``iterations`` smallest block dimensions.

    Clipped to +-``bound`` smallest block dimensions; None for an empty scene or when a block
    touches nothing (floating: no growth of contact regions helps). For analysis and benchmarks.
    """
    if not len(scene):
        return None
    boxes = boxes_of(scene)
    scale = scene_scale(scene)
    contacts = find_contacts(boxes, CONTACT_TOL * scale)
    if all(c.axis == 2 for c in contacts):  # no side contact: a tree's margin is the support rule's
        tree = support_margin(scene)
        if tree is not None:
            return tree
    touched = {c.b for c in contacts} | {c.a for c in contacts}
    if not set(range(len(scene))) <= touched:
        return None
    planar = scene.is_single_layer()

    def holds(m: float) -> bool:
        return equilibrium_lp(boxes, contacts, scale, planar, margin=m)

    lo, hi = -bound * scale, bound * scale
    if holds(hi):
        return hi
    if not holds(lo):
        return lo
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    return 0.5 * (lo + hi)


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
