"""TransporterPolicy with the SE(3) place head (``place_head="se3"``): labels round-trip and
stay consistent under the SE(2) augmentation, head shapes and gradient flow, correlation
paths, overfitting one synthetic 6DoF demo, save/load, and lerobot-train / lerobot-eval on a
recorded block-insertion-sixdof dataset. Tiny configs (12.5 mm pixels, narrow FCNs)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
import pytest
import torch

from lerobot_transporter import geometry as geo
from lerobot_transporter.geometry import quat_from_swing_twist, swing_twist
from lerobot_transporter.policy import TransporterConfig
from lerobot_transporter.policy.augmentation import (
    image_transform_matrix,
    transform_pixels,
    transform_yaw,
    warp_nearest,
)
from lerobot_transporter.policy.modeling_transporter import TransporterPolicy
from lerobot_transporter.policy.networks import SE3_DOFS, correlate_reference, correlate_window
from lerobot_transporter.policy.se2_labels import action_to_labels
from lerobot_transporter.policy.se3_labels import se3_labels, se3_labels_to_action, se3_pose_errors

torch.set_num_threads(1)

BOUNDS = [[0.25, 0.75], [-0.5, 0.5], [0.0, 0.28]]


def tiny_config(**kw) -> TransporterConfig:
    """80 x 40 images (12.5 mm pixels), 16 px crop, 12 bins, FCN widths / 16, SE(3) head."""
    args = dict(pixel_size=0.0125, crop_size=16, n_rotations=12, width_divisor=16, augment=False, device="cpu",
                place_head="se3")
    args.update(kw)
    return TransporterConfig(**args)


def pose_action(p0, yaw0, p1, z1, roll, pitch, yaw_rel, ps, z0=0.01) -> torch.Tensor:
    """Pick pixel + pick yaw, place pixel + z and the place orientation G = Rz(yaw_rel) Ry(pitch)
    Rx(roll) relative to the pick (R_place = G R_pick) -> 14-number action (float64)."""
    q0 = geo.quat_from_yaw(yaw0)
    q1 = geo.quat_multiply(geo.quat_from_euler(roll, pitch, yaw_rel), q0)
    xyz0 = [0.25 + p0[1] * ps, -0.5 + p0[0] * ps, z0]
    xyz1 = [0.25 + p1[1] * ps, -0.5 + p1[0] * ps, z1]
    return torch.tensor(xyz0 + list(q0) + xyz1 + list(q1), dtype=torch.float64)


def random_actions(n, ps, shape, rng, on_bins=None):
    acts = []
    for _ in range(n):
        p0 = (int(rng.integers(4, shape[0] - 4)), int(rng.integers(4, shape[1] - 4)))
        p1 = (int(rng.integers(4, shape[0] - 4)), int(rng.integers(4, shape[1] - 4)))
        yaw_rel = rng.uniform(-math.pi, math.pi)
        if on_bins:
            yaw_rel = -int(rng.integers(0, on_bins)) * 2 * math.pi / on_bins
        roll, pitch = rng.uniform(-math.pi / 4, math.pi / 4, 2)
        acts.append(pose_action(p0, rng.uniform(-math.pi, math.pi), p1, rng.uniform(0.05, 0.15), roll, pitch,
                                yaw_rel, ps))
    return torch.stack(acts)


def quat_dist(a, b) -> float:
    return max(geo.quat_angle(a[i].tolist(), b[i].tolist()) for i in range(a.shape[0]))


def relative_place_quats(action) -> torch.Tensor:
    """G = R_place R_pick^-1 of each action, (B, 4)."""
    return torch.tensor(np.stack([geo.quat_multiply(a[10:14].tolist(), geo.quat_inverse(a[3:7].tolist()))
                                  for a in action]))


# --------------------------------------------------------------------------------------
# Labels
# --------------------------------------------------------------------------------------


def decode(t, i: int, frame: str) -> np.ndarray:
    """The relative place rotation of label ``i`` in ``frame``, composed by hand."""
    r, p, yaw = float(t["roll"][i]), float(t["pitch"][i]), -float(t["theta"][i])
    if frame == "yaw":
        return geo.quat_from_euler(r, p, yaw)  # Rz(yaw) Ry(pitch) Rx(roll)
    angle = math.hypot(r, p)
    swing = [r / angle * math.sin(angle / 2), p / angle * math.sin(angle / 2), 0.0, math.cos(angle / 2)]
    return geo.quat_multiply(swing, geo.quat_from_yaw(yaw))  # S(roll, pitch) Rz(yaw)


@pytest.mark.parametrize("frame", ["world", "yaw"])
def test_se3_labels_round_trip_exact(frame):
    """pose -> labels -> pose is exact (1e-5) when the pixels and the yaw sit on the grid."""
    rng = np.random.default_rng(0)
    ps, shape, n = 0.003125, (320, 160), 36
    action = random_actions(64, ps, shape, rng, on_bins=n if frame == "yaw" else None)
    if frame == "world":  # put the swing-twist yaw (not the Euler one) on the grid
        g = relative_place_quats(action)
        for i in range(64):
            swing, twist = swing_twist(g[i].numpy())
            q = quat_from_swing_twist(swing, round(twist / (2 * math.pi / n)) * 2 * math.pi / n)
            action[i, 10:14] = torch.from_numpy(geo.quat_multiply(q, action[i, 3:7].numpy()))
    p0, p1, _ = action_to_labels(action, BOUNDS, ps, shape, n)
    t = se3_labels(action, n, tilt_frame=frame)
    assert t["bin"].dtype == torch.long and all(t[k].shape == (64,) for k in ("z", "roll", "pitch", "theta"))
    height = torch.full((64, *shape), 0.01, dtype=torch.float64)
    out = se3_labels_to_action(p0, p1, t["bin"], t["z"], t["roll"], t["pitch"], height, BOUNDS, ps, n,
                               tilt_frame=frame).double()
    assert (out[:, [0, 1, 7, 8, 9]] - action[:, [0, 1, 7, 8, 9]]).abs().max() < 1e-5
    assert torch.allclose(out[:, 3:7], torch.tensor([0.0, 0, 0, 1], dtype=torch.float64).expand(64, 4))
    assert quat_dist(out[:, 10:14], relative_place_quats(action)) < 1e-5
    # the decomposition itself, composed by hand
    for i in range(8):
        assert geo.quat_angle(decode(t, i, frame), relative_place_quats(action[i:i + 1])[0].tolist()) < 1e-6


def test_se3_world_tilt_is_the_targets_alone():
    """The oracle places an object picked at yaw c into a tilted target F with G = F Rz(-c).
    The world-frame labels' roll / pitch are the target's swing whatever c is (the place
    features can see them); the Euler labels in the place-yaw frame change with c (the
    rotated query crop hides c) -- the reason "world" is the default."""
    rng = np.random.default_rng(7)
    for _ in range(10):
        target = geo.quat_from_euler(*rng.uniform(-math.pi / 4, math.pi / 4, 2), rng.uniform(-math.pi, math.pi))
        acts = []
        for c in (0.0, math.pi / 2, 2.0):  # the object's yaw where it is picked
            place = geo.quat_multiply(target, geo.quat_inverse(geo.quat_from_yaw(c)))
            acts.append(torch.tensor([0.5, 0, 0.01, 0, 0, 0, 1, 0.5, 0.2, 0.1, *place], dtype=torch.float64))
        action = torch.stack(acts)
        world, euler = se3_labels(action, 36), se3_labels(action, 36, tilt_frame="yaw")
        swing, _ = swing_twist(target)
        assert torch.allclose(world["roll"], torch.full((3,), swing[0], dtype=torch.float64), atol=1e-9)
        assert torch.allclose(world["pitch"], torch.full((3,), swing[1], dtype=torch.float64), atol=1e-9)
        tilt = math.hypot(*swing)
        if tilt > 0.2:  # a quarter turn of c swaps the Euler roll and pitch (up to sign)
            assert (euler["roll"] - euler["roll"][0]).abs().max() > 0.05 or (euler["pitch"] - euler["pitch"][0]).abs().max() > 0.05


def test_se3_tilt_frame_is_checked():
    with pytest.raises(ValueError, match="tilt_frame"):
        se3_labels(torch.zeros(1, 14), 36, tilt_frame="gripper")
    with pytest.raises(ValueError, match="se3_tilt_frame"):
        tiny_config(se3_tilt_frame="place")


def test_se3_pose_errors():
    a = pose_action((10, 10), 0.3, (20, 20), 0.10, 0.2, -0.1, 3.0, 0.003125).unsqueeze(0)
    b = pose_action((10, 10), 0.3, (20, 20), 0.12, 0.25, -0.1, -3.0, 0.003125).unsqueeze(0)
    e = se3_pose_errors(a, b)
    assert e["z"].item() == pytest.approx(0.02)
    # tilt: the angle between the swings, blind to the yaw: same swing, other yaw -> 0; 0.05 rad
    # further about the same horizontal axis -> 0.05
    def world(swing, twist):
        return torch.tensor([0.5, 0, 0.01, 0, 0, 0, 1, 0.5, 0.2, 0.1, *quat_from_swing_twist(swing, twist)])[None]
    assert se3_pose_errors(world((0.3, -0.4), 1.0), world((0.3, -0.4), -2.0))["tilt"].item() == pytest.approx(0, abs=1e-7)
    assert se3_pose_errors(world((0.3, -0.4), 1.0), world((0.33, -0.44), 1.0))["tilt"].item() == pytest.approx(0.05)
    assert e["roll"].item() == pytest.approx(0.05, abs=1e-9) and e["pitch"].item() == pytest.approx(0.0, abs=1e-9)
    assert e["yaw"].item() == pytest.approx(2 * math.pi - 6.0, abs=1e-9)


def test_se3_labels_pure_yaw_match_se2_bins():
    """Without tilt, the SE(3) bin equals the SE(2) label (yaw_pick - yaw_place) and roll =
    pitch = 0; the oracle's identity pick makes G the place orientation itself."""
    rng = np.random.default_rng(1)
    ps, shape, n = 0.003125, (320, 160), 36
    acts = []
    for _ in range(32):
        acts.append(pose_action((50, 50), rng.uniform(-3, 3), (100, 90), 0.1, 0.0, 0.0, rng.uniform(-3, 3), ps))
    action = torch.stack(acts)
    _, _, rot = action_to_labels(action, BOUNDS, ps, shape, n)
    t = se3_labels(action, n)
    assert torch.equal(t["bin"], rot)
    assert t["roll"].abs().max() < 1e-9 and t["pitch"].abs().max() < 1e-9


@pytest.mark.parametrize("frame", ["world", "yaw"])
def test_se3_labels_follow_the_se2_augmentation(frame):
    """Augment image + labels with an SE(2) transform, decode the labels: the result is the
    augmented 6DoF pose (pick and place rotated by Rz(a) about the image-centre axis)."""
    rng = np.random.default_rng(2)
    ps, shape, n = 0.0125, (80, 40), 12
    H, W = shape
    for _trial in range(10):
        action = random_actions(1, ps, shape, rng)
        a = float(rng.uniform(-math.pi, math.pi))
        trans = torch.tensor([[float(rng.normal(0, 3)), float(rng.normal(0, 3))]], dtype=torch.float64)
        pivot = torch.tensor([[W / 2.0, H / 2.0]], dtype=torch.float64)
        m = image_transform_matrix(torch.tensor([a], dtype=torch.float64), trans, pivot)
        assert transform_yaw(m).item() == pytest.approx(a)
        p0, p1, _ = action_to_labels(action, BOUNDS, ps, shape, n)
        exact0, q0 = transform_pixels(p0, m)
        exact1, q1 = transform_pixels(p1, m)
        if not all(0 <= float(e[0, 0]) < H and 0 <= float(e[0, 1]) < W for e in (exact0, exact1)):
            continue
        # image and label pixels move together (a marker at the place pixel stays under the label)
        img = torch.zeros(1, 1, H, W)
        img[0, 0, p1[0, 0], p1[0, 1]] = 1.0
        warped = warp_nearest(img, m)
        r, c = q1[0].clamp(torch.tensor(0), torch.tensor([H - 1, W - 1]))
        assert warped[0, 0, r - 1:r + 2, c - 1:c + 2].sum() >= 1.0
        t = se3_labels(action, n, aug_yaw=transform_yaw(m), tilt_frame=frame)
        # the augmented 6DoF pose: world rotation Rz(a) of both poses
        rz = geo.quat_from_yaw(a)
        g_aug = geo.quat_multiply(geo.quat_multiply(rz, relative_place_quats(action)[0].tolist()),
                                  geo.quat_inverse(rz))
        assert geo.quat_angle(decode(t, 0, frame), g_aug) < 1e-6
        assert t["z"][0].item() == pytest.approx(action[0, 9].item())  # the rotation is about z
        # the quantised decoding through the action is within half a bin of it
        height = torch.zeros(1, H, W, dtype=torch.float64)
        out = se3_labels_to_action(q0, q1, t["bin"], t["z"], t["roll"], t["pitch"], height, BOUNDS, ps, n,
                                   tilt_frame=frame)
        assert geo.quat_angle(out[0, 10:14].double().tolist(), g_aug) <= math.pi / n + 1e-5
        xy1 = torch.tensor([0.25 + exact1[0, 1] * ps, -0.5 + exact1[0, 0] * ps])
        assert (out[0, 7:9].double() - xy1).abs().max() <= ps / 2 + 1e-6


# --------------------------------------------------------------------------------------
# Head
# --------------------------------------------------------------------------------------


def random_batch(cfg: TransporterConfig, B: int, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    H, W = cfg.image_shape
    rng = np.random.default_rng(seed)
    return {
        "observation.images.color": torch.rand(B, 3, H, W, generator=g),
        "observation.heightmap": torch.rand(B, 1, H, W, generator=g) * 30.0,
        "action": random_actions(B, cfg.pixel_size, (H, W), rng).float(),
    }


def test_config_validation():
    assert TransporterConfig(device="cpu").place_head == "se2"
    with pytest.raises(ValueError, match="place_head"):
        TransporterConfig(device="cpu", place_head="se4")
    with pytest.raises(ValueError, match="se3_channels"):
        TransporterConfig(device="cpu", se3_channels=25)
    with pytest.raises(ValueError, match="se3_window"):
        TransporterConfig(device="cpu", se3_window=6)


def test_window_correlation_matches_full_correlation():
    g = torch.Generator().manual_seed(0)
    key = torch.randn(2, 4, 30, 26, generator=g)
    kernel = torch.randn(2, 5, 4, 9, 9, generator=g)
    full = correlate_reference(key, kernel)  # (2, 5, 22, 18)
    p1 = torch.tensor([[1, 16], [10, 9]])  # one window crosses the border
    ks = torch.tensor([[4, 0, 1], [1, 2, 3]])
    for name in ("reference", "grouped", "fft"):
        win = correlate_window(key, kernel, p1, ks, 5, name)
        assert win.shape == (2, 3, 5, 5)
        for b in range(2):
            for j in range(3):
                for dr in range(-2, 3):
                    for dc in range(-2, 3):
                        r, c = int(p1[b, 0]) + dr, int(p1[b, 1]) + dc
                        if 0 <= r < 22 and 0 <= c < 18:
                            assert abs(win[b, j, dr + 2, dc + 2] - full[b, ks[b, j], r, c]) < 1e-4


def test_per_channel_window_correlation_splits_the_summed_one():
    """``per_channel`` gives each channel's correlation (from the reference, channel by
    channel) at the window; their sum is the summed correlation."""
    g = torch.Generator().manual_seed(1)
    key = torch.randn(2, 4, 30, 26, generator=g)
    kernel = torch.randn(2, 5, 4, 9, 9, generator=g)
    p1 = torch.tensor([[3, 16], [10, 9]])
    ks = torch.tensor([[4, 0, 1], [1, 2, 3]])
    for name in ("reference", "grouped", "fft"):
        per = correlate_window(key, kernel, p1, ks, 5, name, per_channel=True)
        assert per.shape == (2, 3, 5, 5, 4)
        summed = correlate_window(key, kernel, p1, ks, 5, name)
        assert (per.sum(-1) - summed).abs().max() < 1e-3
        for c in range(4):
            one = correlate_window(key[:, c:c + 1], kernel[:, :, c:c + 1], p1, ks, 5, "reference")
            assert (per[..., c] - one).abs().max() < 1e-3


def test_se3_values_is_checked():
    with pytest.raises(ValueError, match="se3_values"):
        tiny_config(se3_values="concat")


@pytest.mark.parametrize("separate", [True, False])
def test_se3_lr_gives_the_regression_its_own_adam_group(separate):
    """se3_lr: the regression's own parameters (MLPs, and the rpz FCNs when separate) train at
    se3_lr in their own Adam group, everything else at lr, each parameter in exactly one group;
    unset, the optimizer gets all parameters at lr."""
    with pytest.raises(ValueError, match="se3_lr"):
        tiny_config(se3_lr=0.0)
    torch.manual_seed(0)
    plain = TransporterPolicy(tiny_config(se3_separate_networks=separate))
    assert [id(p) for p in plain.get_optim_params()] == [id(p) for p in plain.parameters()]
    cfg = tiny_config(se3_separate_networks=separate, lr=3e-4, se3_lr=1e-4)
    policy = TransporterPolicy(cfg).train()
    groups = policy.get_optim_params()
    t = policy.transport
    own = list(t.mlps.parameters()) + (list(t.rpz_key.parameters()) + list(t.rpz_query.parameters()) if separate else [])
    assert {id(p) for p in groups[1]["params"]} == {id(p) for p in own} and groups[1]["lr"] == 1e-4
    everything = [id(p) for g in groups for p in g["params"]]
    assert sorted(everything) == sorted(id(p) for p in policy.parameters())  # each once
    assert not separate or {id(p) for p in t.key.parameters()} <= {id(p) for p in groups[0]["params"]}
    optimizer = cfg.get_optimizer_preset().build(groups)  # what lerobot-train does
    assert [g["lr"] for g in optimizer.param_groups] == [3e-4, 1e-4]
    watched = (next(t.mlps["z"].parameters()), next(policy.attention.parameters()))  # one from each group
    before = [p.detach().clone() for p in watched]
    loss, _ = policy(random_batch(cfg, 2))
    loss.backward()
    optimizer.step()
    assert all(not torch.equal(b, a) for b, a in zip(before, watched))


@pytest.mark.parametrize("separate,values", [(True, "summed"), (False, "summed"), (True, "per_channel")])
def test_head_shapes_and_gradient_flow(separate, values):
    cfg = tiny_config(se3_separate_networks=separate, se3_values=values)
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg).train()
    H, W = cfg.image_shape
    batch = random_batch(cfg, 2)
    raw, _ = policy.inputs(batch)
    p0 = torch.tensor([[10, 5], [60, 30]])
    key, kernel = policy.transport.features(raw, p0)
    d = 3 if separate else 24  # the SE(2) pair's channels
    assert key.shape == (2, d, H + 16, W + 16) and kernel.shape == (2, 12, d, 17, 17)
    assert policy.transport.logits(key, kernel).shape == (2, 12, H, W)
    preds, valid = policy.transport.regress(raw, p0, torch.tensor([[0, 0], [40, 20]]), torch.tensor([0, 5]))
    assert set(preds) == set(SE3_DOFS) and all(p.shape == (2, 3, 7, 7) for p in preds.values())
    assert valid.shape == (2, 3, 7, 7) and int(valid[0].sum()) == 3 * 16 and bool(valid[1].all())
    loss, info = policy(batch)
    assert {"loss_pick", "loss_place", "loss_z", "loss_roll", "loss_pitch"} <= set(info)
    assert loss.item() == pytest.approx(sum(info[f"loss_{k}"] for k in ("pick", "place", *SE3_DOFS)), rel=1e-5)
    loss.backward()
    for dof in SE3_DOFS:
        assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in policy.transport.mlps[dof].parameters())
    # the output bias gets the summed gradient of each output channel
    if separate:
        for net in (policy.transport.key, policy.transport.query):  # the place cross-entropy's
            assert (net.head[1].conv3.bias.grad.abs() > 0).all()
        for net in (policy.transport.rpz_key, policy.transport.rpz_query):  # the regression's
            assert net.head[1].conv3.bias.grad.shape == (24,) and (net.head[1].conv3.bias.grad.abs() > 0).all()
    else:
        for net in (policy.transport.key, policy.transport.query):
            # channels 3..23 carry only the regression losses
            assert (net.head[1].conv3.bias.grad[3:24].abs() > 0).all()


def test_separate_regression_query_on_window_crops_only():
    """The separate regression network runs its query on the window's 3 rotated crops only;
    the values equal those of the query on all 12 crops, correlated with the reference
    implementation, at the window's bins and pixels (wrapping bins, image borders)."""
    cfg = tiny_config()
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg).eval()
    T = policy.transport
    raw, _ = policy.inputs(random_batch(cfg, 2))
    p0, p1, rot = torch.tensor([[10, 5], [60, 30]]), torch.tensor([[2, 38], [40, 20]]), torch.tensor([0, 11])
    from lerobot_transporter.policy.networks import rotated_crops, window_indices
    from lerobot_transporter.policy.preprocessing import pad_and_normalize
    with torch.no_grad():
        preds, valid = T.regress(raw, p0, p1, rot, correlation="fft")
        x = pad_and_normalize(raw, T.pad, T.pad)
        crops = rotated_crops(x, p0, T.n_rotations, T.crop_size, T.pad)
        q = T.rpz_query(crops.reshape(-1, *crops.shape[2:]))
        q = torch.nn.functional.pad(q, (0, 1, 0, 1)).view(2, 12, 24, 17, 17)
        key = T.rpz_key(x)
        ks, _ = window_indices(p1, rot, 12, cfg.image_shape, 7, 1)
        for dof, sl in T.slices.items():
            full = correlate_reference(key[:, sl], q[:, :, sl])  # (B, 12, H, W)
            full = torch.nn.functional.pad(full, (3, 3, 3, 3))
            for b in range(2):
                r, c = int(p1[b, 0]), int(p1[b, 1])
                want = T.mlps[dof](full[b, ks[b], r:r + 7, c:c + 7])
                got = preds[dof][b]
                assert ((got - want).abs() * valid[b]).max() <= 1e-4 * want.abs().max().clamp_min(1.0)


def test_fft_and_reference_agree_in_se3_policy():
    cfg = tiny_config()
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg)
    raw, _ = policy.inputs(random_batch(cfg, 2))
    p0, p1, rot = torch.tensor([[10, 5], [60, 30]]), torch.tensor([[20, 20], [3, 38]]), torch.tensor([0, 11])
    with torch.no_grad():
        key, kernel = policy.transport.features(raw, p0)
        ref, _ = policy.transport.regress(raw, p0, p1, rot, correlation="reference")
        fft, _ = policy.transport.regress(raw, p0, p1, rot, correlation="fft")
        lr, lf = policy.transport.logits(key, kernel, "reference"), policy.transport.logits(key, kernel, "fft")
    assert (lr - lf).abs().max() <= 1e-4 * lr.abs().max().clamp_min(1.0)
    for dof in SE3_DOFS:
        assert (ref[dof] - fft[dof]).abs().max() <= 1e-4 * ref[dof].abs().max().clamp_min(1.0)


def test_bfloat16_inference_with_the_separate_regression_networks(monkeypatch):
    """inference_dtype="bfloat16" runs the regression FCNs in bfloat16 too (where bfloat16 is
    native, as set here); the correlations and MLPs stay float32, and the pose is a finite 6DoF one."""
    from lerobot_transporter.policy import precision

    monkeypatch.setattr(precision, "cpu_bf16_capability", lambda: (True, "AMX-BF16"))
    cfg = tiny_config(inference_dtype="bfloat16")
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg).eval()
    seen = []
    policy.transport.rpz_key.register_forward_hook(lambda m, i, o: seen.append(o.dtype))
    policy.transport.mlps["z"].register_forward_hook(lambda m, i, o: seen.append(o.dtype))
    batch = random_batch(cfg, 2)
    del batch["action"]
    a = policy.select_action(batch)
    assert seen == [torch.bfloat16, torch.float32]
    assert a.dtype == torch.float32 and torch.isfinite(a).all()
    assert torch.allclose(a[:, 10:14].norm(dim=1), torch.ones(2), atol=1e-6)


def test_select_action_returns_a_6dof_pose_and_skips_final_frames():
    cfg = tiny_config()
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg)
    batch = random_batch(cfg, 3)
    a = policy.select_action(batch)
    assert a.shape == (3, 14) and a.dtype == torch.float32
    assert torch.allclose(a[:, 10:14].norm(dim=1), torch.ones(3), atol=1e-6)
    assert torch.allclose(a[:, 3:7], torch.tensor([0.0, 0, 0, 1]))
    policy.train()
    done = torch.tensor([[False], [True], [False]])
    per, _ = policy({**batch, "next.done": done}, reduction="none")
    two, info = policy({**batch, "next.done": done})
    assert info["action_frames"] == 2.0 and per[1] == 0
    assert two.item() == pytest.approx(((per[0] + per[2]) / 2).item(), rel=1e-5)


def test_viz_qmaps_action_is_the_policys_6dof_action():
    """The Q-map views (ravens-viz, the rerun wrapper, PNG export) execute and draw the same
    6DoF action as select_action, not an SE(2) pose with the height-map z."""
    from lerobot_transporter.viz.qmaps import compute_qmaps

    cfg = tiny_config()
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg).eval()
    batch = random_batch(cfg, 2)
    del batch["action"]
    expected = policy.select_action(batch)
    got = torch.stack([torch.from_numpy(q.action) for q in compute_qmaps(policy, batch)])
    assert torch.allclose(got, expected, atol=1e-6)


# --------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------


def assert_overfits_one_6dof_demo(cfg: TransporterConfig) -> None:
    """After 150 Adam steps on one tilted, floating place the argmax place, bin and the
    regressed z (1 cm), roll and pitch (3 deg) of ``cfg``'s policy match the labels."""
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg).train()
    H, W = cfg.image_shape
    action = pose_action((20, 12), 0.7, (55, 28), 0.11, math.radians(25), math.radians(-30), -2 * math.pi / 12 * 3,
                         cfg.pixel_size).float().unsqueeze(0)
    g = torch.Generator().manual_seed(1)
    batch = {"observation.images.color": torch.rand(1, 3, H, W, generator=g),
             "observation.heightmap": torch.rand(1, 1, H, W, generator=g) * 30.0, "action": action}
    t = se3_labels(action, cfg.n_rotations)
    opt = cfg.get_optimizer_preset().build(policy.get_optim_params())
    for _ in range(150):
        loss, info = policy(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    out = policy.select_action(batch)
    p0, p1, _ = action_to_labels(action, BOUNDS, cfg.pixel_size, (H, W), cfg.n_rotations)
    q0, q1, _ = action_to_labels(out, BOUNDS, cfg.pixel_size, (H, W), cfg.n_rotations)
    assert torch.equal(q0, p0) and torch.equal(q1, p1)
    got = se3_labels(out, cfg.n_rotations)
    assert got["bin"].item() == t["bin"].item()
    assert abs(got["z"].item() - t["z"].item()) < 0.01
    assert abs(got["roll"].item() - t["roll"].item()) < math.radians(3)
    assert abs(got["pitch"].item() - t["pitch"].item()) < math.radians(3)


def test_tiny_model_overfits_one_6dof_demo():
    assert_overfits_one_6dof_demo(tiny_config(lr=3e-3))


@pytest.mark.parametrize("backbone", ["resnet", "equivariant"])
def test_save_load_round_trip(tmp_path, backbone):
    cfg = tiny_config(backbone=backbone)
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg)
    policy.save_pretrained(tmp_path)
    loaded = TransporterPolicy.from_pretrained(tmp_path)
    assert loaded.config.place_head == "se3" and loaded.config.se3_channels == 24
    assert loaded.config.backbone == backbone and type(loaded.transport) is type(policy.transport)
    sd0, sd1 = policy.state_dict(), loaded.state_dict()
    assert sd0.keys() == sd1.keys() and all(torch.equal(sd0[k], sd1[k]) for k in sd0)
    assert any(k.startswith("transport.mlps.pitch") for k in sd0)
    batch = random_batch(cfg, 2)
    assert torch.equal(policy.select_action(batch), loaded.select_action(batch))


# --------------------------------------------------------------------------------------
# lerobot-train / lerobot-eval on a recorded block-insertion-sixdof dataset
# --------------------------------------------------------------------------------------


def _run(cmd, cwd, timeout):
    env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    proc = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    return proc


@pytest.fixture(scope="module")
def sixdof_checkpoint(tmp_path_factory):
    """Record 2 oracle episodes of block-insertion-sixdof, train 2 steps of the se3 policy with
    lerobot-train -> the checkpoint's pretrained_model folder."""
    pytest.importorskip("pybullet")
    tmp = tmp_path_factory.mktemp("sixdof")
    data = tmp / "data"
    _run([sys.executable, "-m", "lerobot_transporter.scripts.record", "--task", "block-insertion-sixdof",
          "--episodes", "2", "--root", str(data), "--heightmap-source", "orthographic", "--no-progress"], tmp, 600)
    out = tmp / "train"
    _run([sys.executable, "-m", "lerobot.scripts.lerobot_train",
          "--dataset.repo_id=local/ravens_block-insertion-sixdof", f"--dataset.root={data}", "--policy.type=transporter", "--policy.place_head=se3",
          "--policy.width_divisor=16", "--policy.n_rotations=12", "--policy.device=cpu", "--num_workers=0",
          "--policy.lr=3e-4", "--policy.se3_lr=1e-4",
          "--steps=2", "--batch_size=2", "--env_eval_freq=0", "--save_freq=2", "--log_freq=1",
          "--wandb.enable=false", f"--output_dir={out}"], tmp, 600)
    return out / "checkpoints" / "last" / "pretrained_model"


def test_lerobot_train_sixdof(sixdof_checkpoint):
    for name in ("config.json", "model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json"):
        assert (sixdof_checkpoint / name).exists(), name
    policy = TransporterPolicy.from_pretrained(sixdof_checkpoint)
    assert policy.config.place_head == "se3" and policy.config.image_shape == (320, 160)
    # --policy.se3_lr: the saved optimizer state holds the regression's own group at its lr
    groups = json.loads((sixdof_checkpoint.parent / "training_state" / "optimizer_param_groups.json").read_text())
    assert [g["lr"] for g in groups] == [3e-4, 1e-4] and policy.config.se3_lr == 1e-4
    H, W = policy.config.image_shape
    batch = {"observation.images.color": torch.rand(1, 3, H, W), "observation.heightmap": torch.rand(1, H, W) * 30}
    a = policy.select_action(batch)
    assert a.shape == (1, 14) and torch.allclose(a[:, 10:14].norm(dim=1), torch.ones(1), atol=1e-6)


@pytest.mark.slow
def test_lerobot_eval_sixdof(sixdof_checkpoint, tmp_path):
    """One episode of lerobot-eval on block-insertion-sixdof with the 2-step checkpoint."""
    proc = _run([sys.executable, "-m", "lerobot.scripts.lerobot_eval", f"--policy.path={sixdof_checkpoint}",
                 "--env.type=ravens", "--env.task=block-insertion-sixdof", "--env.heightmap_source=orthographic",
                 "--eval.n_episodes=1", "--eval.batch_size=1", "--eval.use_async_envs=false", "--policy.device=cpu",
                 f"--output_dir={tmp_path / 'eval'}"], tmp_path, 600)
    assert "pc_success" in proc.stdout + proc.stderr
