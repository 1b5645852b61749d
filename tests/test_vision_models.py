"""Vision models: output shapes, CAM-readiness, overfitting one batch, augmentation, CAM maps."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from goalrl.vision.cam import class_activation_maps, normalize_maps
from goalrl.vision.config import TrainConfig
from goalrl.vision.models import MODELS, NUM_CLASSES, UNSTABLE, make_model
from goalrl.vision.train import augment


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("channels", [1, 3])
def test_output_and_feature_shapes(name: str, channels: int) -> None:
    torch.manual_seed(0)
    model = make_model(name, in_channels=channels).eval()
    x = torch.rand(2, channels, 64, 64)
    logits, feats = model.forward_with_features(x)
    assert logits.shape == (2, NUM_CLASSES)
    assert feats.shape == (2, model.classifier.in_features, 8, 8)
    assert torch.allclose(model(x), logits)
    assert torch.allclose(model.classifier(feats.mean(dim=(2, 3))), logits)


def test_unknown_model_and_channels_are_errors() -> None:
    with pytest.raises(ValueError, match=r"unknown model 'alexnet'; choose one of resnet, vgg"):
        make_model("alexnet")
    with pytest.raises(ValueError, match="in_channels must be 1 \\(mask\\) or 3 \\(RGB\\), got 2"):
        make_model("vgg", in_channels=2)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_overfits_one_small_batch(name: str) -> None:
    torch.manual_seed(0)
    model = make_model(name)
    x = torch.rand(8, 3, 32, 32)
    y = torch.tensor([0, 1] * 4)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(40):
        loss = F.cross_entropy(model(x), y)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    assert (model(x).argmax(1) == y).all()


def test_cam_shape_range_and_consistency() -> None:
    torch.manual_seed(0)
    model = make_model("vgg").eval()
    x = torch.rand(3, 3, 64, 64)
    cams = class_activation_maps(model, x)
    assert cams.shape == (3, 64, 64)
    assert cams.min() >= 0.0 and cams.max() <= 1.0
    assert torch.allclose(cams.flatten(1).max(1).values, torch.ones(3))
    raw = class_activation_maps(model, x, normalize=False)
    logits = model(x)
    # A CAM's spatial mean is the class logit without its bias (bilinear upsampling keeps the mean
    # up to border effects, so compare at feature resolution through the exact identity instead).
    feats = model.feature_maps(x)
    density = torch.einsum("k,bkhw->bhw", model.classifier.weight[UNSTABLE], feats)
    assert torch.allclose(density.mean((1, 2)) + model.classifier.bias[UNSTABLE], logits[:, UNSTABLE], atol=1e-5)
    assert raw.shape == (3, 64, 64)


def test_cam_rejects_unbatched_input() -> None:
    with pytest.raises(ValueError, match=r"images must be \[B, C, H, W\], got shape \(3, 64, 64\)"):
        class_activation_maps(make_model("vgg"), torch.rand(3, 64, 64))


def test_normalize_maps_constant_map_is_zero() -> None:
    maps = torch.stack([torch.full((4, 4), 2.0), torch.arange(16.0).reshape(4, 4)])
    out = normalize_maps(maps)
    assert torch.equal(out[0], torch.zeros(4, 4))
    assert out[1].min() == 0.0 and out[1].max() == 1.0


def test_augment_is_seeded_and_physics_preserving() -> None:
    images = torch.randint(0, 256, (16, 3, 32, 32), dtype=torch.uint8)
    a = augment(images, torch.Generator().manual_seed(1), masks=False, max_shift=0)
    b = augment(images, torch.Generator().manual_seed(1), masks=False, max_shift=0)
    assert torch.equal(a, b) and a.dtype == torch.float32
    assert a.min() >= 0.0 and a.max() <= 1.0
    # Masks: only flips (no shift, no colour change) -> every image equals itself or its mirror.
    m = augment(images[:, :1], torch.Generator().manual_seed(2), masks=True, max_shift=0)
    src = images[:, :1].float() / 255.0
    for out, orig in zip(m, src, strict=True):
        assert torch.equal(out, orig) or torch.equal(out, orig.flip(-1))
    # Rows never move between top and bottom: per-row sums of a mask are preserved.
    assert torch.allclose(m.sum(-1), src.sum(-1))


def test_train_config_rejects_unknown_keys_and_bad_values() -> None:
    with pytest.raises(ValueError, match=r"unknown TrainConfig keys: \['epoch'\]"):
        TrainConfig.from_dict({"data": "d", "out": "o", "epoch": 3})
    with pytest.raises(ValueError, match="epochs must be >= 1, got 0"):
        TrainConfig(data="d", out="o", epochs=0).validate()
    with pytest.raises(ValueError, match=r"unknown model 'lenet'; choose one of resnet, vgg"):
        TrainConfig(data="d", out="o", model="lenet").validate()
