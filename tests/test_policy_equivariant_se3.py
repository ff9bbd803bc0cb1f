"""``backbone="equivariant"`` with ``place_head="se3"`` (``EquivariantTransportSE3``): the
regressed z is invariant and the world tilt (roll, pitch) turns with group rotations of the
scene, checked numerically in float64 on tiny networks; the group elements' world angles agree
with the augmentation's; config refusals; training on one 6DoF demo; save / load."""

from __future__ import annotations

import math
import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import pytest
import torch

from lerobot_transporter.policy.augmentation import image_transform_matrix, transform_pixels, transform_yaw
from lerobot_transporter.policy.equivariant import EquivariantTransportSE3, group_world_angles
from lerobot_transporter.policy.modeling_transporter import TransporterPolicy
from lerobot_transporter.policy.networks import SE3_DOFS, correlate_window, window_indices
from lerobot_transporter.policy.preprocessing import pad_and_normalize

from test_policy_equivariant import eq_policy, rot, rot_pixels, scene
from test_policy_se3 import assert_overfits_one_6dof_demo, tiny_config as se3_config

torch.set_num_threads(1)


def eq_se3_config(**kw):
    return se3_config(**{"backbone": "equivariant", "group_order": 4, **kw})


@pytest.mark.parametrize("n", [1, 2, 4])
def test_group_world_angles_match_the_augmentation(n):
    """Group element g = torch.rot90 by g * 4 / N quarter turns: as a pixel transform it is the
    augmentation's rotation by phi_g (same pixels), whose world yaw is phi_g = -g 360 / N deg."""
    cos, sin = group_world_angles(n)
    side = 40
    pix = torch.tensor([[0, 0], [3, 17], [39, 5], [21, 38]])
    pivot = torch.tensor([[(side - 1) / 2, (side - 1) / 2]], dtype=torch.float64)
    for g in range(n):
        phi = -2 * math.pi * g / n
        assert (cos[g].item(), sin[g].item()) == pytest.approx((math.cos(phi), math.sin(phi)), abs=1e-12)
        m = image_transform_matrix(torch.tensor([phi], dtype=torch.float64), torch.zeros(1, 2, dtype=torch.float64),
                                   pivot)
        _, moved = transform_pixels(pix, m.expand(len(pix), -1, -1))
        assert torch.equal(moved, rot_pixels(pix, side, g * 4 // n))
        assert math.cos(transform_yaw(m).item() - phi) == pytest.approx(1.0)


@pytest.mark.parametrize("n, r", [(4, 1), (4, 2), (4, 3), (2, 2)])
def test_regression_is_equivariant_to_scene_rotations(n, r):
    """Scene, pick and place turned by r quarter turns: the z window turns with them, and the
    tilt vector (roll, pitch) in each window value is the original one turned by the world
    angle of the rotation; the bins stay."""
    policy = eq_policy(place_head="se3", group_order=n)
    t = policy.transport
    assert type(t) is EquivariantTransportSE3
    raw, p0 = scene(policy, B=2, seed=3)
    g = torch.Generator().manual_seed(4)
    p1 = torch.randint(0, 40, (2, 2), generator=g)
    bins = torch.tensor([0, 7])
    with torch.no_grad():
        out, valid = t.regress(raw, p0, p1, bins)
        out2, valid2 = t.regress(rot(raw, r), rot_pixels(p0, 40, r), rot_pixels(p1, 40, r), bins)
    assert out["z"].shape == (2, 3, 7, 7) and out["roll"].abs().max() > 1e-8
    assert torch.equal(valid2, rot(valid, r))
    scale = max(v.abs().max().item() for v in out.values())
    tol = dict(rtol=0, atol=1e-9 * scale)
    torch.testing.assert_close(out2["z"], rot(out["z"], r), **tol)
    phi = -r * math.pi / 2  # world yaw of rot90 by r (test_group_world_angles_match_the_augmentation)
    c, s = round(math.cos(phi)), round(math.sin(phi))
    roll, pitch = rot(out["roll"], r), rot(out["pitch"], r)
    torch.testing.assert_close(out2["roll"], c * roll - s * pitch, **tol)
    torch.testing.assert_close(out2["pitch"], s * roll + c * pitch, **tol)


def test_trivial_group_reads_the_tilt_as_the_paper_head_does():
    """With N = 1 every DoF is its MLP on the slice's summed window correlation, as in
    ``networks.TransportSE3`` (summed values)."""
    policy = eq_policy(place_head="se3", group_order=1)
    t = policy.transport
    raw, p0 = scene(policy, B=1)
    p1, bins = torch.tensor([[10, 20]]), torch.tensor([2])
    with torch.no_grad():
        out, _ = t.regress(raw, p0, p1, bins)
        ks, _ = window_indices(p1, bins, 12, (40, 40), 7, 1)
        x = pad_and_normalize(raw, t.pad, t.pad)
        key, kernel = t.rpz_key(x), t.query_kernels(raw, x, p0, t.rpz_query, bins=ks)
        own = torch.arange(3).expand_as(ks)
        for dof in SE3_DOFS:
            sl = t.slices[dof]
            expected = t.mlps[dof](correlate_window(key[:, sl], kernel[:, :, sl], p1, own, 7))
            torch.testing.assert_close(out[dof], expected)
    assert key.shape[1] == 24 and t.cos_g.tolist() == [1.0] and t.sin_g.tolist() == [0.0]


@pytest.mark.parametrize("kw, field", [
    ({"se3_channels": 18}, "se3_channels"),  # 18 is not 4 x fields
    ({"se3_channels": 16}, "se3_channels"),  # 4 fields: not a multiple of 3
    ({"se3_separate_networks": False}, "se3_separate_networks"),
    ({"se3_values": "per_channel"}, "se3_values"),
    ({"se3_tilt_frame": "yaw"}, "se3_tilt_frame"),
])
def test_equivariant_se3_config_fields_are_checked(kw, field):
    with pytest.raises(ValueError, match=field):
        eq_se3_config(**kw)


def test_equivariant_se3_builds_with_its_own_regression_adam_group():
    cfg = eq_se3_config(se3_lr=1e-4)
    policy = TransporterPolicy(cfg)
    t = policy.transport
    assert type(t) is EquivariantTransportSE3 and t.rpz_key.group_order == 4
    groups = policy.get_optim_params()
    own = {id(p) for p in t.regression_parameters()}
    assert groups[1]["lr"] == 1e-4 and {id(p) for p in groups[1]["params"]} == own
    assert not own & {id(p) for p in groups[0]["params"]}
    assert len(own) + len(groups[0]["params"]) == len(list(policy.parameters()))


def test_equivariant_se3_overfits_one_6dof_demo():
    """As the paper model's test (test_policy_se3): after a short training on one tilted,
    floating place the argmax pick, place and bin and the regressed z (1 cm), roll and pitch
    (3 deg) match the labels."""
    assert_overfits_one_6dof_demo(eq_se3_config(lr=3e-3))
