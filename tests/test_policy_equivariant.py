"""``backbone="equivariant"`` (policy/equivariant.py): the C_N layers, pick and place maps are
equivariant to rotations of the scene and of the picked object, checked numerically in float64
on tiny networks; config checks; training on a fixed batch; lerobot-train smoke run."""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import pytest
import torch

from lerobot_transporter.policy.equivariant import (
    EquivariantResNet,
    EquivariantTransport,
    GroupConv,
    LiftingConv,
    bin_group_elements,
    equivariant_query_window,
)
from lerobot_transporter.policy.modeling_transporter import TransporterPolicy
from lerobot_transporter.policy.networks import correlate_fft, scaled_widths

from _helpers import load_benchmark
from test_policy import random_batch, tiny_config
from test_policy_train import POLICY_ARGS, H, W, _make_dataset, _train_two_steps

torch.set_num_threads(1)

TINY = scaled_widths(16)
SQUARE = (0.25, 0.75, -0.25, 0.25, 0.0, 0.28)  # 40 x 40 px at 12.5 mm: 90 deg maps the scene onto itself


def rot(x: torch.Tensor, r: int) -> torch.Tensor:
    """Rotate maps (..., S, S) by r * 90 deg (the group element r of C_4)."""
    return torch.rot90(x, r, dims=(-2, -1))


def act(x: torch.Tensor, r: int, n: int) -> torch.Tensor:
    """C_n element r (r * 360 / n deg) on regular fields (B, C * n, S, S): rotate, roll the group channels."""
    y = rot(x, r * 4 // n).unflatten(-3, (-1, n))
    return torch.roll(y, r, dims=-3).flatten(-4, -3)


def rot_pixels(p: torch.Tensor, side: int, r: int) -> torch.Tensor:
    """Pixels (B, 2) (row, col) of a side x side map after ``rot(., r)``."""
    for _ in range(r % 4):
        p = torch.stack([side - 1 - p[:, 1], p[:, 0]], dim=1)
    return p


def eq_policy(**kw) -> TransporterPolicy:
    torch.manual_seed(0)
    args = dict(backbone="equivariant", group_order=4, bounds=SQUARE)
    args.update(kw)
    return TransporterPolicy(tiny_config(**args)).double().eval()


# --------------------------------------------------------------------------------------
# Config
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("kw, field", [
    ({"backbone": "e2cnn"}, "backbone"),
    ({"backbone": "equivariant", "group_order": 8}, "group_order"),
    ({"backbone": "equivariant", "group_order": 3}, "group_order"),
    ({"backbone": "equivariant", "n_rotations": 10}, "group_order"),
    ({"backbone": "equivariant", "transport_query": "features"}, "transport_query"),
])
def test_equivariant_config_fields_are_checked(kw, field):
    with pytest.raises(ValueError, match=field):
        tiny_config(**kw)


def test_default_backbone_is_the_paper_resnet():
    cfg = tiny_config()
    assert cfg.backbone == "resnet"
    assert type(TransporterPolicy(cfg).transport).__name__ == "Transport"


def test_speed_benchmark_has_the_equivariant_variant():
    assert load_benchmark("policy_speed").parse_impl("fft-equi") == {"correlation": "fft", "backbone": "equivariant"}


# --------------------------------------------------------------------------------------
# Layers and FCN
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [2, 4])
@pytest.mark.parametrize("side", [16, 17])
def test_layers_and_fcn_are_equivariant(n, side):
    """Lifting conv, group conv and the whole FCN, on an even grid (rotated about its centre corner)
    and an odd one (about its centre pixel): f(g x) = g f(x) for the generator g of C_n."""
    torch.manual_seed(0)
    x = torch.randn(2, 6, side, side, dtype=torch.float64)
    lift = LiftingConv(6, 3, 3, n).double()
    assert torch.allclose(lift(rot(x, 4 // n)), act(lift(x), 1, n), atol=1e-12)
    h = torch.randn(2, 3 * n, side, side, dtype=torch.float64)
    conv = GroupConv(3, 2, 3, n).double()
    assert torch.allclose(conv(act(h, 1, n)), act(conv(h), 1, n), atol=1e-12)
    net = EquivariantResNet(6, 2, TINY, n).double()
    y = net(x)
    assert y.shape == (2, 2 * n, side, side) and y.abs().max() > 1e-6
    torch.testing.assert_close(net(rot(x, 4 // n)), act(y, 1, n), rtol=0, atol=1e-12 * y.abs().max().item())


def test_fcn_refuses_sides_off_the_grid():
    net = EquivariantResNet(6, 1, TINY, 4)
    with pytest.raises(ValueError, match="multiples of 8"):
        net(torch.zeros(1, 6, 20, 20))


# --------------------------------------------------------------------------------------
# Pick and place maps
# --------------------------------------------------------------------------------------


def scene(policy, B=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    H, W = policy.config.image_shape
    raw = torch.rand(B, 6, H, W, generator=g, dtype=torch.float64)
    raw[:, 3:] *= 0.03
    p0 = torch.stack([torch.randint(0, H, (B,), generator=g), torch.randint(0, W, (B,), generator=g)], dim=1)
    return raw, p0


@pytest.mark.parametrize("r", [1, 2, 3])
def test_pick_logits_rotate_with_the_scene(r):
    policy = eq_policy()
    raw, _ = scene(policy)
    with torch.no_grad():
        logits = policy.attention(raw)
        turned = policy.attention(rot(raw, r))
    assert logits.shape == (2, 40, 40)
    torch.testing.assert_close(turned, rot(logits, r), rtol=0, atol=1e-10 * logits.abs().max().item())


@pytest.mark.parametrize("r", [1, 2])
def test_place_logits_rotate_with_scene_and_pick_in_every_bin(r):
    """Scene and pick turned by r * 90 deg: every bin's place map turns with it, the bins stay
    (the picked object and its target turn together), all 12 bins, not only the group's 4."""
    policy = eq_policy()
    raw, p0 = scene(policy)
    with torch.no_grad():
        logits = policy.transport(raw, p0)
        turned = policy.transport(rot(raw, r), rot_pixels(p0, 40, r))
    assert logits.shape == (2, 12, 40, 40)
    torch.testing.assert_close(turned, rot(logits, r), rtol=0, atol=1e-9 * logits.abs().max().item())


def test_rotating_the_picked_object_alone_shifts_the_bins():
    """The query window (the picked object) turned by 90 deg: its kernels are the original ones
    n / N bins on, in every bin, so the place logits against the same key shift by n / N bins."""
    policy = eq_policy()
    t = policy.transport
    raw, p0 = scene(policy)
    with torch.no_grad():
        win = t.query_window(raw, p0)
        assert win.shape[-1] == equivariant_query_window(16) == 33
        kern = t.kernels_from_window(win)
        kern_turned = t.kernels_from_window(rot(win, 1))
        shift = 12 // 4
        torch.testing.assert_close(kern_turned, torch.roll(kern, -shift, dims=1), rtol=0,
                                   atol=1e-10 * kern.abs().max().item())
        key = t.features(raw, p0)[0]
        torch.testing.assert_close(correlate_fft(key, kern_turned), torch.roll(correlate_fft(key, kern), -shift, dims=1))


def test_group_bins_are_the_exact_group_action():
    """Kernels of bins that are group elements (k = j n / N) are the query features' centre
    crop under the group element j (rotate + roll), with no resampling."""
    policy = eq_policy()
    t = policy.transport
    raw, p0 = scene(policy)
    with torch.no_grad():
        win = t.query_window(raw, p0)
        kern = t.kernels_from_window(win)
        feats = t.query(win)
        c, r = feats.shape[-1] // 2, t.pad
        centre = feats[..., c - r:c + r + 1, c - r:c + r + 1]
        for j in range(4):
            torch.testing.assert_close(kern[:, j * 3], act(centre, j, 4), rtol=0, atol=0)
    assert bin_group_elements(36, 4).tolist() == [0] * 5 + [1] * 9 + [2] * 9 + [3] * 9 + [0] * 4


def test_real_shape_is_equivariant_to_half_turns():
    """On the 80 x 40 (non-square, the Ravens aspect ratio) tiny scene, the group element 180 deg
    maps the image onto itself: pick and place maps turn with it."""
    policy = eq_policy(bounds=tiny_config().bounds)
    raw, p0 = scene(policy)
    with torch.no_grad():
        pick, place = policy.attention(raw), policy.transport(raw, p0)
        pick2 = policy.attention(rot(raw, 2))
        place2 = policy.transport(rot(raw, 2), torch.stack([79 - p0[:, 0], 39 - p0[:, 1]], dim=1))
    torch.testing.assert_close(pick2, rot(pick, 2), rtol=0, atol=1e-10 * pick.abs().max().item())
    torch.testing.assert_close(place2, rot(place, 2), rtol=0, atol=1e-9 * place.abs().max().item())


@pytest.mark.parametrize("transport_channels, channels", [(3, 4), (8, 8), (2, 4)])
def test_query_runs_once_per_pick_on_one_window(transport_channels, channels):
    """One query forward per pick, on one 33 x 33 window; transport_channels counts correlation
    channels: max(1, c // 4) regular fields of 4 group channels."""
    policy = eq_policy(transport_channels=transport_channels)
    seen = []
    policy.transport.query.register_forward_hook(lambda m, args, out: seen.append(tuple(args[0].shape)))
    raw, p0 = scene(policy, B=3)
    with torch.no_grad():
        key, kernel = policy.transport.features(raw, p0)
    assert seen == [(3, 6, 33, 33)]
    assert kernel.shape == (3, 12, channels, 17, 17) and key.shape == (3, channels, 56, 56)


# --------------------------------------------------------------------------------------
# Training and LeRobot
# --------------------------------------------------------------------------------------


def test_equivariant_model_trains_on_a_fixed_batch_and_acts():
    cfg = tiny_config(backbone="equivariant", lr=1e-3)
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg).train()
    batch = random_batch(cfg, 2, seed=1)
    opt = cfg.get_optimizer_preset().build(policy.get_optim_params())
    losses = []
    for _ in range(21):
        loss, info = policy(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append((info["loss_pick"], info["loss_place"]))
    # 8.06 -> 5.45 and 10.64 -> 1.54 when written (uniform logits: log(80 * 40) and log(12 * 80 * 40))
    assert losses[-1][0] < 0.85 * losses[0][0] and losses[-1][1] < 0.5 * losses[0][1], losses
    action = policy.select_action(batch)
    assert action.shape == (2, 14) and torch.isfinite(action).all()


def test_checkpointing_gives_the_same_gradients():
    cfg = tiny_config(backbone="equivariant")
    batch = random_batch(cfg, 1, seed=2)
    grads = []
    for ckpt in (False, True):
        torch.manual_seed(0)
        policy = TransporterPolicy(tiny_config(backbone="equivariant", activation_checkpointing=ckpt)).train()
        policy(batch)[0].backward()
        grads.append([p.grad.clone() for p in policy.parameters()])
    for a, b in zip(*grads):
        torch.testing.assert_close(a, b)


def test_lerobot_train_smoke_equivariant(tmp_path):
    root = tmp_path / "data"
    _make_dataset(root)
    ckpt = _train_two_steps(root, tmp_path / "train", [*POLICY_ARGS, "--policy.backbone=equivariant",
                                                       "--policy.group_order=4"])
    policy = TransporterPolicy.from_pretrained(ckpt)
    assert policy.config.backbone == "equivariant" and type(policy.transport) is EquivariantTransport
    batch = {"observation.images.color": torch.rand(1, 3, H, W), "observation.heightmap": torch.rand(1, H, W) * 30}
    assert policy.select_action(batch).shape == (1, 14)
