"""The stability-classifier registry (torch-free, so the CLI lists models without importing torch).

Register a new architecture (a ``GAPClassifier`` subclass taking ``in_channels``) with
``@MODELS.register("name")``; ``goalrl vision train --model name`` then accepts it.
"""

from __future__ import annotations

from typing import Any

from goalrl.core.registry import Registry

MODELS: Registry[Any] = Registry("model", {
    "vgg": "goalrl.vision.models:VGGNet",
    "resnet": "goalrl.vision.models:ResNetNet",
})
