"""CNN stability classifiers with a global-average-pooling head, so class activation maps are free.

Every model maps an image batch ``x`` of shape ``[B, C, H, W]`` (float in [0, 1]; ``C`` = 3 for RGB,
1 for foreground masks; twice that for a two-view model, the front and side images stacked as
channels, ``goalrl.vision.data``) to logits ``[B, 2]``. Class index 1 is *stable*, 0 is *unstable*
(``STABLE``/``UNSTABLE``), matching the dataset's ``label`` (1 = stable).

A model is ``features`` (convolutions, ``[B, K, h, w]``) -> spatial mean -> ``classifier``
(one ``nn.Linear(K, 2)``). The class activation map of class ``c`` is
``sum_k classifier.weight[c, k] * features[:, k]`` (Zhou et al. 2016), see ``goalrl.vision.cam``.
Trained from scratch: no pretrained weights exist on this machine.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from goalrl.vision.registry import MODELS

UNSTABLE = 0
STABLE = 1
NUM_CLASSES = 2
# Fixed input normalisation (images in [0, 1]); BatchNorm takes care of the rest.
INPUT_MEAN = 0.5
INPUT_STD = 0.25


class GAPClassifier(nn.Module):
    """Base class: ``features`` -> global average pooling -> one linear layer (CAM-ready)."""

    features: nn.Module
    classifier: nn.Linear

    def feature_maps(self, x: Tensor) -> Tensor:
        """Last convolutional feature maps, ``[B, K, h, w]``, for input ``[B, C, H, W]`` in [0, 1]."""
        return self.features((x - INPUT_MEAN) / INPUT_STD)

    def forward(self, x: Tensor) -> Tensor:
        """Logits ``[B, 2]`` (index 1 = stable) for images ``[B, C, H, W]`` in [0, 1]."""
        return self.classifier(self.feature_maps(x).mean(dim=(2, 3)))

    def forward_with_features(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``(logits [B, 2], feature maps [B, K, h, w])`` in one pass."""
        feats = self.feature_maps(x)
        return self.classifier(feats.mean(dim=(2, 3))), feats


def _conv_bn_relu(cin: int, cout: int, stride: int = 1) -> list[nn.Module]:
    return [
        nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    ]


class VGGNet(GAPClassifier):
    """Compact VGG-style net: stages of 3x3 conv-BN-ReLU with a 2x2 max-pool between stages.

    ``convs_per_stage[i]`` convolutions of width ``widths[i]`` in stage ``i``. The defaults cost
    about 30 MFLOP-MACs per 64 px image (trainable at a few hundred images/s on one CPU core) and
    give 8x8 feature maps for a 64 px input (the last stage is not pooled, so CAMs keep detail).
    """

    def __init__(
        self,
        in_channels: int = 3,
        widths: Sequence[int] = (16, 32, 64, 128),
        convs_per_stage: Sequence[int] = (1, 1, 2, 2),
    ) -> None:
        super().__init__()
        if len(widths) != len(convs_per_stage):
            raise ValueError("widths and convs_per_stage must have the same length")
        layers: list[nn.Module] = []
        cin = in_channels
        for i, (width, n_convs) in enumerate(zip(widths, convs_per_stage, strict=True)):
            if i > 0:
                layers.append(nn.MaxPool2d(2))
            for _ in range(n_convs):
                layers += _conv_bn_relu(cin, width)
                cin = width
        self.features = nn.Sequential(*layers)
        self.classifier = nn.Linear(cin, NUM_CLASSES)


class BasicBlock(nn.Module):
    """ResNet basic block: two 3x3 convs with a (projected where needed) identity shortcut."""

    def __init__(self, cin: int, cout: int, stride: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            *_conv_bn_relu(cin, cout, stride),
            nn.Conv2d(cout, cout, 3, padding=1, bias=False),
            nn.BatchNorm2d(cout),
        )
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or cin != cout:
            self.shortcut = nn.Sequential(
                nn.Conv2d(cin, cout, 1, stride=stride, bias=False), nn.BatchNorm2d(cout)
            )

    def forward(self, x: Tensor) -> Tensor:
        return torch.relu(self.body(x) + self.shortcut(x))


class ResNetNet(GAPClassifier):
    """ResNet-style net: a stride-2 3x3 stem, then stages of ``blocks_per_stage`` basic blocks.

    Stage ``i`` has width ``widths[i]`` and its first block has stride ``strides[i]``. The defaults
    give 8x8 feature maps for a 64 px input. ``widths=(64, 128, 256, 512)``, ``strides=(1, 2, 2,
    2)``, ``blocks_per_stage=2`` is ResNet-18-sized.
    """

    def __init__(
        self,
        in_channels: int = 3,
        widths: Sequence[int] = (16, 32, 64, 128),
        strides: Sequence[int] = (1, 2, 2, 1),
        blocks_per_stage: int = 1,
    ) -> None:
        super().__init__()
        if len(widths) != len(strides):
            raise ValueError("widths and strides must have the same length")
        layers: list[nn.Module] = _conv_bn_relu(in_channels, widths[0], stride=2)
        cin = widths[0]
        for width, stride in zip(widths, strides, strict=True):
            for j in range(blocks_per_stage):
                layers.append(BasicBlock(cin, width, stride=stride if j == 0 else 1))
                cin = width
        self.features = nn.Sequential(*layers)
        self.classifier = nn.Linear(cin, NUM_CLASSES)


def make_model(name: str, in_channels: int = 3, views: int = 1) -> GAPClassifier:
    """Build model ``name`` ("vgg" | "resnet") for ``in_channels`` input channels per view (3 RGB,
    1 mask) and ``views`` views stacked as channels (1 the front, 2 the front and side)."""
    factory = MODELS.get(name)
    if in_channels not in (1, 3):
        raise ValueError(f"in_channels must be 1 (mask) or 3 (RGB), got {in_channels}")
    if views not in (1, 2):
        raise ValueError(f"views must be 1 (front) or 2 (front and side), got {views}")
    model: GAPClassifier = factory(in_channels=in_channels * views)
    return model


def input_channels(model: GAPClassifier) -> int | None:
    """The channels the model's first convolution reads (None: it has none)."""
    first = next((m for m in model.modules() if isinstance(m, nn.Conv2d)), None)
    return None if first is None else int(first.in_channels)


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
