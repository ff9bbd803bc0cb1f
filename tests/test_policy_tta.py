"""Test-time rotations (``TransporterConfig.test_time_rotations``): the views are rotated back
correctly, the pick moves with each view, the bins do not shift, batches equal single samples."""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import pytest
import torch
from torch import nn

from lerobot_transporter.policy import TransporterConfig
from lerobot_transporter.policy.augmentation import transform_pixels
from lerobot_transporter.policy.modeling_transporter import TransporterPolicy

torch.set_num_threads(1)


def tiny_config(**kw) -> TransporterConfig:
    """80 x 40 images (12.5 mm pixels), 16 px crop, 12 bins, FCN widths / 16."""
    args = dict(pixel_size=0.0125, crop_size=16, n_rotations=12, width_divisor=16, augment=False, device="cpu")
    args.update(kw)
    return TransporterConfig(**args)


def marker_batch(cfg, pick_marker, place_marker, B=1) -> dict:
    """Colour channel 0 marks the pick object, channel 1 the place target (one pixel each)."""
    H, W = cfg.image_shape
    color = torch.zeros(B, 3, H, W)
    color[:, 0, pick_marker[0], pick_marker[1]] = 1.0
    color[:, 1, place_marker[0], place_marker[1]] = 1.0
    return {"observation.images.color": color, "observation.heightmap": torch.full((B, 1, H, W), 10.0)}


class PointwisePick(nn.Module):
    """Pick logits = 50 x colour channel 0: equivariant to any rotation, peaked at the marker."""

    def forward(self, raw):
        return 50.0 * raw[:, 0]


class PointwiseTransport(nn.Module):
    """Place logits peaked at the colour-1 marker in bin ``place_bin`` whatever the view; records
    the pick pixel it is given for each view."""

    def __init__(self, n, place_bin):
        super().__init__()
        self.n, self.place_bin, self.picks = n, place_bin, []

    def features(self, raw, p0):
        self.picks.append(p0.clone())
        return raw[:, 1:2], torch.zeros(1)

    def logits(self, key, kernel):
        out = torch.zeros(key.shape[0], self.n, *key.shape[-2:])
        out[:, self.place_bin] = 50.0 * key[:, 0]
        return out


def test_config_checks_test_time_rotations():
    for bad in (0, -2, 2.5, True):
        with pytest.raises(ValueError, match="test_time_rotations"):
            tiny_config(test_time_rotations=bad)
    assert TransporterConfig().test_time_rotations == 1  # the paper's single view by default


@pytest.mark.parametrize("k", [4, 6])
def test_views_are_rotated_back_and_the_pick_moves_with_each_view(k):
    cfg = tiny_config(test_time_rotations=k)
    policy = TransporterPolicy(cfg).eval()
    policy.attention = PointwisePick()
    policy.transport = PointwiseTransport(cfg.n_rotations, place_bin=5)
    pick, place = (38, 18), (45, 25)  # near the centre (40, 20): every view sees both
    raw, _ = policy.inputs(marker_batch(cfg, pick, place))
    prob, p0 = policy.pick_distribution(raw)
    assert p0.tolist() == [list(pick)]
    assert prob.sum().item() == pytest.approx(1.0, abs=1e-5)
    place_prob, p1, rot, features = policy.place_distribution(raw, p0)
    assert p1.tolist() == [list(place)] and rot.tolist() == [5] and features is None
    assert place_prob.sum().item() == pytest.approx(1.0, abs=1e-5)
    # view j was given the pick rotated with its scene
    views = policy.view_transforms(1)
    assert len(policy.transport.picks) == k
    for m, given in zip(views, policy.transport.picks):
        assert given.tolist() == transform_pixels(p0, m)[1].tolist()
    # the action is the one for these pixels and bin
    action = policy.select_action(marker_batch(cfg, pick, place))
    expected = policy.action_from_pixels(p0, p1, rot, torch.full((1, *cfg.image_shape), 0.01), raw)
    assert torch.allclose(action, expected)


def test_a_view_that_loses_the_pick_is_left_out():
    cfg = tiny_config(test_time_rotations=4)
    policy = TransporterPolicy(cfg).eval()
    policy.attention = PointwisePick()
    policy.transport = PointwiseTransport(cfg.n_rotations, place_bin=2)
    # row 2 is 38 rows above the centre: the 90 / 270 deg views put it outside the 40-px width
    pick, place = (2, 20), (40, 22)
    raw, _ = policy.inputs(marker_batch(cfg, pick, place))
    _, p0 = policy.pick_distribution(raw)
    assert p0.tolist() == [list(pick)]
    _, p1, rot, _ = policy.place_distribution(raw, p0)
    assert p1.tolist() == [list(place)] and rot.tolist() == [2]


def test_one_view_is_the_plain_policy_and_batches_equal_single_samples():
    torch.manual_seed(0)
    cfg = tiny_config()
    policy = TransporterPolicy(cfg).eval()
    g = torch.Generator().manual_seed(1)
    H, W = cfg.image_shape
    batch = {"observation.images.color": torch.rand(3, 3, H, W, generator=g),
             "observation.heightmap": torch.rand(3, 1, H, W, generator=g) * 30.0}
    raw, _ = policy.inputs(batch)
    logits = policy.attention(raw).flatten(1)
    assert policy.pick_distribution(raw)[1].tolist() == torch.stack(
        [logits.argmax(1) // W, logits.argmax(1) % W], 1).tolist()
    policy.config.test_time_rotations = 6
    together = policy.select_action(batch)
    assert torch.isfinite(together).all() and together.shape == (3, 14)
    alone = torch.cat([policy.select_action({k: v[i:i + 1] for k, v in batch.items()}) for i in range(3)])
    assert torch.allclose(together, alone, atol=1e-6)
