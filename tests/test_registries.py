"""A backend and a model registered here, in the test module, are accepted by the command line.

The README's extension guide promises this: ``@register_backend`` / ``MODELS.register`` and the name
works in ``goalrl rl train --backend``, ``goalrl data generate --backend`` and ``goalrl vision train
--model``, because every choice list is read from the registries.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from goalrl.backends import BACKENDS, StabilityResult, register_backend
from goalrl.cli import main
from goalrl.core.registry import Registry
from goalrl.scene import Scene
from goalrl.towers.writer import GenerateConfig, generate
from goalrl.vision.models import NUM_CLASSES, GAPClassifier
from goalrl.vision.registry import MODELS


class ToyBackend:
    """Every scene stands and nothing moves: the simplest backend that satisfies the protocol."""

    name = "toy"

    def check_stability(self, scene: Scene, seconds: float = 2.0, hz: int = 1000,
                        tau: float | None = None, early_exit: bool = True) -> StabilityResult:
        n = len(scene)
        quats = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
        return StabilityResult(True, 0.0, np.zeros(n), 0, "toy", 0.05 if tau is None else tau,
                               {"final_centers": scene.centers, "final_quaternions": quats})

    def close(self) -> None:
        pass


class ToyNet(GAPClassifier):
    """One convolution: the smallest CAM-ready classifier."""

    def __init__(self, in_channels: int = 3) -> None:
        super().__init__()
        self.features = nn.Sequential(nn.Conv2d(in_channels, 4, 3, padding=1), nn.ReLU())
        self.classifier = nn.Linear(4, NUM_CLASSES)


@pytest.fixture
def toys() -> Iterator[None]:
    register_backend("toy")(ToyBackend)
    MODELS.register("toy", ToyNet)
    yield
    BACKENDS.unregister("toy")
    MODELS.unregister("toy")


def _rows(root: Path) -> list[dict]:
    lines = (root / "images" / "metadata.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines]


def test_registry_lists_builtins_without_importing_them() -> None:
    reg: Registry[object] = Registry("widget", {"a": "goalrl.no_such_module:thing"})
    assert reg.names() == ["a"] and "a" in reg  # listed, never imported
    with pytest.raises(ValueError, match="^unknown widget 'b'; choose one of a$"):
        reg.get("b")
    with pytest.raises(ModuleNotFoundError):
        reg.get("a")


def test_data_generate_accepts_a_registered_backend(toys: None, tmp_path: Path) -> None:
    out = tmp_path / "toy-data"
    assert main(["data", "generate", "--out", str(out), "--backend", "toy", "--groups", "4B-2D-Uni",
                 "--per-group", "2", "--image-size", "32", "--natural-rate", "--workers", "1",
                 "--no-progress"]) == 0
    rows = _rows(out)
    assert [r["stop_reason"] for r in rows] == ["toy", "toy"]
    assert all(r["stable"] for r in rows)


def test_rl_train_accepts_a_registered_backend(toys: None, tmp_path: Path) -> None:
    out = tmp_path / "toy-rl"
    assert main(["rl", "train", "--env", "stacking", "--blocks", "2", "--backend", "toy",
                 "--steps", "400", "--epochs", "2", "--n-envs", "4", "--out", str(out),
                 "--no-progress"]) == 0
    assert json.loads((out / "results.json").read_text())["config"]["backend"] == "toy"


def test_vision_train_accepts_a_registered_model(toys: None, tmp_path: Path) -> None:
    data = tmp_path / "data"
    generate(data, GenerateConfig(groups=("4B-2D-Uni",), per_group=4, image_size=32,
                                  backend="pymunk"), workers=1, progress=False)
    run = tmp_path / "run"
    assert main(["vision", "train", "--data", str(data), "--out", str(run), "--model", "toy",
                 "--epochs", "1", "--image-size", "32", "--no-progress"]) == 0
    state = torch.load(run / "model.pt", weights_only=False)
    assert state["config"]["model"] == "toy"


def test_unregistered_names_are_refused_by_the_parser(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["vision", "train", "--data", "d", "--out", "o", "--model", "toy"]) == 2
    assert capsys.readouterr().err.startswith(
        "goalrl: error: argument --model: unknown model 'toy'; choose one of resnet, vgg\n")
