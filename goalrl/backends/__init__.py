"""Physics backends: the only package that imports pymunk, pybullet or mujoco.

``TAU_RELATIVE`` and ``default_tau`` are the stability threshold tau every backend, the dataset
writer and the robot use: a block that moves more than tau (``TAU_RELATIVE`` times the scene's
smallest block dimension) makes the tower unstable.
"""

from goalrl.backends._monitor import TAU_RELATIVE, default_tau
from goalrl.backends.base import (
    BACKENDS,
    Backend,
    StabilityResult,
    available_backends,
    make_backend,
    register_backend,
)

__all__ = ["BACKENDS", "TAU_RELATIVE", "Backend", "StabilityResult", "available_backends",
           "default_tau", "make_backend", "register_backend"]
