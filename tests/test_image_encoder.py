"""The camera tracks' image encoders and training augmentation."""

from __future__ import annotations

import pytest
import torch
from torch.nn import functional as F

from tfp_bench.agents.configs import PolicyConfig
from tfp_bench.agents.model import SpatialSoftmax, image_cnn
from tfp_bench.training.augment import random_shift
from tfp_bench.training.config import TrainConfig


def test_random_shift_crops_the_padded_image_at_a_seeded_offset():
    imgs = torch.rand(6, 3, 16, 12)
    a = random_shift(imgs, 3, torch.Generator().manual_seed(0))
    b = random_shift(imgs, 3, torch.Generator().manual_seed(0))
    c = random_shift(imgs, 3, torch.Generator().manual_seed(1))
    assert a.shape == imgs.shape and a.equal(b) and not a.equal(c)
    padded = F.pad(imgs, (3, 3, 3, 3), mode="replicate")
    offsets = []
    for i in range(6):  # every output is one window of its own padded image
        windows = [(dy, dx) for dy in range(7) for dx in range(7) if padded[i, :, dy:dy + 16, dx:dx + 12].equal(a[i])]
        assert len(windows) == 1, i
        offsets.append(windows[0])
    assert len(set(offsets)) > 1  # an offset per image, not one for the batch
    assert random_shift(imgs, 0, torch.Generator()).equal(imgs)


def test_spatial_softmax_returns_the_peak_position():
    f = torch.zeros(2, 3, 9, 5)
    f[0, 0, 0, 4] = f[0, 1, 8, 0] = f[0, 2, 4, 2] = 60.0
    f[1, :, 2, 1] = 60.0
    out = SpatialSoftmax()(f)  # (B, 2C): x of each channel, then y
    assert out.shape == (2, 6)
    torch.testing.assert_close(out[0], torch.tensor([1.0, -1.0, 0.0, -1.0, 1.0, 0.0]), atol=1e-4, rtol=0)
    torch.testing.assert_close(out[1], torch.tensor([-0.5] * 3 + [-0.5] * 3), atol=1e-4, rtol=0)


@pytest.mark.parametrize("kind", ["pool", "keypoints"])
def test_image_encoders_take_any_size(kind):
    net = image_cnn(kind, 64)
    for size in ((64, 64), (48, 80)):
        assert net(torch.rand(2, 3, *size)).shape == (2, 64)


def test_bad_encoder_and_shift_settings_are_refused():
    with pytest.raises(ValueError, match="image_encoder: unknown 'resnet'; valid: pool, keypoints"):
        PolicyConfig(image_encoder="resnet")
    with pytest.raises(ValueError, match="image_shift must be >= 0, got -1"):
        TrainConfig(image_shift=-1)
    with pytest.raises(ValueError, match="unknown image encoder 'x'"):
        image_cnn("x", 8)
