"""Physics backends: the only package that imports pymunk or pybullet."""

from goalrl.backends.base import (
    BACKENDS,
    Backend,
    StabilityResult,
    available_backends,
    make_backend,
    register_backend,
)

__all__ = ["BACKENDS", "Backend", "StabilityResult", "available_backends", "make_backend", "register_backend"]
