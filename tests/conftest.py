"""Shared test setup: one thread for torch (2-core machine), seeded RNG fixture."""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from goalrl.core.threads import set_threads

set_threads(1)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


RECIPES = Path(__file__).resolve().parents[1] / "recipes"


def _load_recipe(name: str) -> ModuleType:
    """Import ``recipes/<name>.py`` as a module (recipes are scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(name, RECIPES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def load_recipe() -> Callable[[str], ModuleType]:
    return _load_recipe
