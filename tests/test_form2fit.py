"""The Form2Fit baseline (``form2fit``): config checks, the place-bin convention of the matching
FCN's turned scenes, the contrastive loss, learning on a fixed batch, and ``lerobot-train`` +
``lerobot-eval``."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest
import torch
from torch import nn

from lerobot_transporter.baselines import Form2FitConfig, Form2FitPolicy
from lerobot_transporter.baselines.modeling_form2fit import contrastive_loss, gaussian_blur, turn
from lerobot_transporter.policy.se2_labels import action_to_labels

from test_policy_train import H, W, _make_dataset, _train_two_steps

TINY = dict(pixel_size=0.0125, width_divisor=16, n_rotations=4, num_negatives=10, device="cpu")


def tiny_policy(**kw) -> Form2FitPolicy:
    torch.manual_seed(0)
    return Form2FitPolicy(Form2FitConfig(**{**TINY, **kw}))


def _action(pick_rc, place_rc, yaw, pixel_size=0.0125):
    """A 14-number action picking at pixel ``pick_rc`` (identity) and placing at ``place_rc`` with yaw."""
    a = torch.zeros(1, 14)
    a[0, 0], a[0, 1] = 0.25 + pick_rc[1] * pixel_size, -0.5 + pick_rc[0] * pixel_size
    a[0, 7], a[0, 8] = 0.25 + place_rc[1] * pixel_size, -0.5 + place_rc[0] * pixel_size
    a[0, 6] = 1.0
    a[0, 12], a[0, 13] = math.sin(yaw / 2), math.cos(yaw / 2)
    return a


@pytest.mark.parametrize("kw, field", [
    (dict(n_rotations=0), "n_rotations"), (dict(descriptor_dim=True), "descriptor_dim"),
    (dict(negative_bins=-1), "negative_bins"), (dict(margin=0.0), "margin"),
    (dict(height_unit="cm"), "height_unit"), (dict(pixel_size=0.0113), "bounds/pixel_size"),
])
def test_config_fields_are_checked(kw, field):
    with pytest.raises(ValueError, match=field):
        Form2FitConfig(**{**TINY, **kw})


@pytest.mark.parametrize("yaw_deg", [90, 180, 270])
def test_the_demo_bin_is_where_the_turned_place_looks_like_the_pick(yaw_deg):
    """A scene with an asymmetric mark at the pick and the same mark turned by the place yaw at the
    place; a 'matching FCN' that returns each pixel's 3 x 3 neighbourhood: the place's descriptor
    equals the pick's (bin 0) exactly in the demo's bin (``action_to_labels``) and in no other."""
    policy = tiny_policy()
    conv = nn.Conv2d(6, 9, 3, padding=1, bias=False)
    with torch.no_grad():
        conv.weight.zero_()
        for i in range(9):
            conv.weight[i, 0, i // 3, i % 3] = 1.0  # channel 0's neighbourhood
    policy.match = conv
    p, q = (20, 12), (55, 26)
    raw = torch.zeros(1, 6, H, W)
    mark = [(0, 0), (0, 1), (1, 0), (-1, -1)]  # (d_row, d_col), no rotational symmetry
    psi = math.radians(yaw_deg)
    for dr, dc in mark:
        raw[0, 0, p[0] + dr, p[1] + dc] = 1.0
        # world yaw psi turns (x = col, y = row) offsets by R(psi)
        rc = round(math.sin(psi) * dc + math.cos(psi) * dr), round(math.cos(psi) * dc - math.sin(psi) * dr)
        raw[0, 0, q[0] + rc[0], q[1] + rc[1]] = 1.0
    _, _, label = action_to_labels(_action(p, q, psi), policy.config.bounds_array, 0.0125, (H, W), 4)
    with torch.no_grad():
        maps = policy.descriptor_maps(raw, list(range(4)))
    anchor = policy.descriptors_at(maps, torch.tensor([p]), torch.tensor([0]), (H, W))
    dist = [float((policy.descriptors_at(maps, torch.tensor([q]), torch.tensor([k]), (H, W)) - anchor).norm())
            for k in range(4)]
    assert dist[int(label)] == 0.0 and all(d > 0 for k, d in enumerate(dist) if k != int(label)), (label, dist)


def test_turning_by_a_quarter_is_rot90_and_back_is_the_identity():
    x = torch.arange(2 * 3 * 8 * 8, dtype=torch.float32).view(2, 3, 8, 8)
    torch.testing.assert_close(turn(turn(x, math.pi / 2), -math.pi / 2), x)
    assert torch.equal(turn(x, math.pi / 2), torch.rot90(x, 1, dims=(2, 3))) or torch.equal(
        turn(x, math.pi / 2), torch.rot90(x, -1, dims=(2, 3)))


def test_contrastive_loss_and_blur():
    a = torch.zeros(1, 2)
    p = torch.tensor([[3.0, 4.0]])  # distance 5 -> 25
    n = torch.tensor([[[0.5, 0.0], [2.0, 0.0]]])  # margin 1: (1 - 0.5)^2 = 0.25 and 0 -> mean 0.125
    torch.testing.assert_close(contrastive_loss(a, p, n, 1.0), torch.tensor([25.125]))
    delta = torch.zeros(1, 41, 41)
    delta[0, 20, 20] = 1.0
    blurred = gaussian_blur(delta, 3.0)
    assert abs(float(blurred.sum()) - 1.0) < 1e-5 and int(blurred.flatten().argmax()) == 20 * 41 + 20
    assert torch.equal(gaussian_blur(delta, 0.0), delta)


def test_the_model_learns_a_fixed_batch_and_acts():
    policy = tiny_policy(augment=False, lr=1e-3, match_lr=1e-3).train()
    g = torch.Generator().manual_seed(0)
    batch = {"observation.images.color": torch.rand(2, 3, H, W, generator=g),
             "observation.heightmap": torch.rand(2, 1, H, W, generator=g) * 30,
             "action": torch.cat([_action((20, 12), (55, 26), math.pi / 2), _action((60, 30), (10, 8), math.pi)])}
    opt = policy.config.get_optimizer_preset().build(policy.get_optim_params())
    assert [grp["lr"] for grp in opt.param_groups] == [1e-3, 1e-3]
    first = None
    for _ in range(25):
        loss, info = policy(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        first = first or info
    assert info["loss_pick"] < first["loss_pick"] - 1.0 and info["loss_place"] < first["loss_place"] - 1.0
    assert info["loss_match"] < first["loss_match"]
    action = policy.select_action({k: v for k, v in batch.items() if k != "action"})
    assert action.shape == (2, 14) and torch.isfinite(action).all()


@pytest.mark.slow  # about 2-5 minutes on a 2-core machine; run with -m slow
def test_lerobot_train_then_eval(tmp_path):
    """lerobot-train --policy.type=form2fit (2 steps on a 320 x 160 tiny dataset), reload, then
    lerobot-eval of the checkpoint on one block-insertion episode."""
    pytest.importorskip("pybullet")
    root = tmp_path / "data"
    _make_dataset(root, 320, 160)
    ckpt = _train_two_steps(root, tmp_path / "train", ["--policy.type=form2fit", "--policy.width_divisor=16",
                                                        "--policy.n_rotations=4", "--policy.num_negatives=10",
                                                        "--policy.device=cpu"], timeout=600)
    config = json.loads((ckpt / "config.json").read_text())
    assert config["type"] == "form2fit" and config["n_rotations"] == 4
    policy = Form2FitPolicy.from_pretrained(ckpt)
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
