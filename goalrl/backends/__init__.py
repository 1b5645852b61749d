"""Physics backends: the only package that imports pymunk or pybullet."""

from goalrl.backends.base import (
    Backend,
    StabilityResult,
    available_backends,
    make_backend,
    register_backend,
)

__all__ = ["Backend", "StabilityResult", "available_backends", "make_backend", "register_backend"]
