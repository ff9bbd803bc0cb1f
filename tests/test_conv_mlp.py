"""The ConvMLP baseline (``conv_mlp``): config checks, the spatial soft-argmax, the augmentation's
image / target agreement, learning on a fixed batch, and ``lerobot-train`` + ``lerobot-eval``."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch

from lerobot_transporter.baselines import ConvMlpConfig, ConvMlpPolicy
from lerobot_transporter.baselines.modeling_conv_mlp import spatial_soft_argmax

from test_policy_train import H, W, _make_dataset, _train_two_steps

TINY = dict(pixel_size=0.0125, conv_channels=(4, 4, 4), hidden_dims=(16, 16), num_gaussians=3, device="cpu")


def tiny_policy(**kw) -> ConvMlpPolicy:
    torch.manual_seed(0)
    return ConvMlpPolicy(ConvMlpConfig(**{**TINY, **kw}))


def fixed_batch(B: int = 4, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    a = torch.zeros(B, 14)
    a[:, 0] = 0.35 + 0.3 * torch.rand(B, generator=g)
    a[:, 1] = -0.3 + 0.6 * torch.rand(B, generator=g)
    a[:, 2], a[:, 6] = 0.02, 1.0
    a[:, 7] = 0.35 + 0.3 * torch.rand(B, generator=g)
    a[:, 8] = -0.3 + 0.6 * torch.rand(B, generator=g)
    yaw = torch.rand(B, generator=g) * 2 - 1
    a[:, 9], a[:, 12], a[:, 13] = 0.03, torch.sin(yaw / 2), torch.cos(yaw / 2)
    return {"observation.images.color": torch.rand(B, 3, H, W, generator=g),
            "observation.heightmap": torch.rand(B, 1, H, W, generator=g) * 30, "action": a}


@pytest.mark.parametrize("kw, field", [
    (dict(conv_channels=(4, 4)), "conv_channels"), (dict(height_unit="cm"), "height_unit"),
    (dict(hidden_dims=()), "hidden_dims"), (dict(dropout=1.0), "dropout"),
    (dict(action_selection="best"), "action_selection"), (dict(pixel_size=0.05), "bounds/pixel_size"),
])
def test_config_fields_are_checked(kw, field):
    with pytest.raises(ValueError, match=field):
        ConvMlpConfig(**{**TINY, **kw})


def test_missing_or_misshapen_maps_are_named():
    from lerobot.configs.types import FeatureType, PolicyFeature

    cfg = ConvMlpConfig(**TINY)
    cfg.input_features = {"observation.images.color": PolicyFeature(type=FeatureType.VISUAL, shape=(3, H, W))}
    with pytest.raises(ValueError, match=r"missing input feature 'observation\.heightmap'"):
        ConvMlpPolicy(cfg)
    cfg.input_features["observation.heightmap"] = PolicyFeature(type=FeatureType.VISUAL, shape=(1, 2 * H, W))
    with pytest.raises(ValueError, match=rf"'observation\.heightmap' has shape \(1, {2 * H}, {W}\); expected "
                                         rf"\(1, {H}, {W}\)"):
        ConvMlpPolicy(cfg)
    policy = tiny_policy()
    with pytest.raises(KeyError, match=r"no 'observation\.heightmap'"):
        policy.select_action({"observation.images.color": torch.rand(1, 3, H, W)})


def test_spatial_soft_argmax_finds_each_channels_peak():
    x = torch.full((2, 3, 9, 5), -1e4)
    peaks = [[(0, 0), (8, 4), (4, 2)], [(2, 1), (6, 3), (8, 0)]]
    for b, chans in enumerate(peaks):
        for c, (r, col) in enumerate(chans):
            x[b, c, r, col] = 0.0
    z = spatial_soft_argmax(x).view(2, 3, 2)
    want = torch.tensor([[[-1 + r / 4, -1 + col / 2] for r, col in chans] for chans in peaks])
    torch.testing.assert_close(z, want)


def test_augmented_targets_follow_the_warped_maps():
    """A marker drawn at the pick and one at the place: after the random SE(2) augmentation the
    warped maps show each marker where the transformed targets say (within a pixel), for
    rotations up to 180 deg."""
    policy = tiny_policy(aug_rotation_std_deg=180.0)
    batch = fixed_batch(8, seed=3)
    a = batch["action"]
    color = torch.zeros(8, 3, H, W)
    height = torch.zeros(8, 1, H, W)
    p0 = policy.world_to_pixels(a[:, 0:2]).round().long()
    p1 = policy.world_to_pixels(a[:, 7:9]).round().long()
    for b in range(8):
        color[b, 0, p0[b, 0], p0[b, 1]] = 1.0  # red marks the pick
        height[b, 0, p1[b, 0], p1[b, 1]] = 1.0  # height marks the place
    torch.manual_seed(1)
    c2, h2, angle, trans = policy.augment(color, height, a)
    assert angle.abs().max() > 0.5  # the draw really rotates
    from lerobot_transporter.baselines import state_labels as sl

    t = sl.action_targets(a, angle, trans, sl.workspace_centre(policy.config.bounds), 0.1)
    for b in range(8):
        seen0 = torch.nonzero(c2[b, 0] > 0.5).float().mean(0)
        seen1 = torch.nonzero(h2[b, 0] > 0.5).float().mean(0)
        want0 = policy.world_to_pixels(torch.stack([t["pick_x"], t["pick_y"]], -1))[b]
        want1 = policy.world_to_pixels(torch.stack([t["place_x"], t["place_y"]], -1))[b]
        assert (seen0 - want0).abs().max() <= 1.0 and (seen1 - want1).abs().max() <= 1.0
    # the relative place yaw is a property of the move: the augmentation leaves it unchanged
    torch.testing.assert_close(t["yaw"], sl.action_targets(a, None, None, (0.5, 0.0), 0.1)["yaw"])


def test_the_model_learns_a_fixed_batch_and_acts():
    policy = tiny_policy(augment=False, lr=2e-3).train()
    batch = fixed_batch(4)
    batch["next.done"] = torch.tensor([False, False, False, True])
    opt = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    losses = []
    for _ in range(60):
        loss, info = policy(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(info["loss"])
    assert info["action_frames"] == 3.0
    assert losses[-1] < losses[0] - 2.0, losses[::10]
    action = policy.select_action({k: v for k, v in batch.items() if k != "action"})
    assert action.shape == (4, 14) and torch.isfinite(action).all()
    torch.testing.assert_close(action[:, 3:7], torch.tensor([[0.0, 0.0, 0.0, 1.0]] * 4))  # pick at the identity
    torch.testing.assert_close(action[:, 10:14].norm(dim=-1), torch.ones(4))
    mode = tiny_policy(action_selection="mode")
    mode.load_state_dict(policy.state_dict())
    first = mode.select_action(batch)
    torch.testing.assert_close(first, mode.select_action(batch))  # the mode is deterministic


@pytest.mark.slow  # about 2-5 minutes on a 2-core machine; run with -m slow
def test_lerobot_train_then_eval(tmp_path):
    """lerobot-train --policy.type=conv_mlp (2 steps on a 320 x 160 tiny dataset), reload, then
    lerobot-eval of the checkpoint on one block-insertion episode."""
    pytest.importorskip("pybullet")
    root = tmp_path / "data"
    _make_dataset(root, 320, 160)
    ckpt = _train_two_steps(root, tmp_path / "train", ["--policy.type=conv_mlp", "--policy.conv_channels=[4,4,4]",
                                                        "--policy.device=cpu"], timeout=600)
    config = json.loads((ckpt / "config.json").read_text())
    assert config["type"] == "conv_mlp" and config["conv_channels"] == [4, 4, 4]
    policy = ConvMlpPolicy.from_pretrained(ckpt)
    assert policy.select_action({"observation.images.color": torch.rand(1, 3, 320, 160),
                                 "observation.heightmap": torch.rand(1, 320, 160) * 30}).shape == (1, 14)
    env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "lerobot.scripts.lerobot_eval", f"--policy.path={ckpt}", "--policy.device=cpu",
           "--env.type=ravens", "--env.task=block-insertion", "--env.heightmap_source=orthographic",
           "--eval.n_episodes=1", "--eval.batch_size=1", "--eval.use_async_envs=false",
           f"--output_dir={tmp_path / 'eval'}"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert 0.0 <= info["overall"]["avg_sum_reward"] <= 1.0
