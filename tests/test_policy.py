"""TransporterPolicy: config, labels, rotation-sign convention, correlation, batching,
augmentation, overfitting, save/load. Small configs (coarse pixels, narrow FCNs) keep it fast."""

from __future__ import annotations

import math
import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
import pytest
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature

from lerobot_transporter.geometry_torch import quat_from_yaw, yaw_from_quat
from lerobot_transporter.policy import TransporterConfig
from lerobot_transporter.policy.augmentation import perturb
from lerobot_transporter.policy.modeling_transporter import TransporterPolicy
from lerobot_transporter.policy.networks import (
    ResNet43_8s,
    correlate_fft,
    correlate_grouped,
    correlate_reference,
    rotated_crops,
)
from lerobot_transporter.policy.preprocessing import pad_and_normalize
from lerobot_transporter.policy.se2_labels import action_to_labels, labels_to_action

# one thread: the CI machine has 2 shared cores, and thread contention costs far more than it gains
torch.set_num_threads(1)

BOUNDS = [[0.25, 0.75], [-0.5, 0.5], [0.0, 0.28]]


def tiny_config(**kw) -> TransporterConfig:
    """80 x 40 images (12.5 mm pixels), 16 px crop, 12 bins, FCN widths / 16."""
    args = dict(pixel_size=0.0125, crop_size=16, n_rotations=12, width_divisor=16, augment=False, device="cpu")
    args.update(kw)
    return TransporterConfig(**args)


def make_action(p0, yaw0, p1, yaw1, ps, z0=0.0, z1=0.0) -> torch.Tensor:
    """Pixels (row, col) + yaws -> 14-number action (world poses)."""
    def xyz(p, z):
        return [0.25 + p[1] * ps, -0.5 + p[0] * ps, z]

    q0 = quat_from_yaw(torch.tensor(float(yaw0))).tolist()
    q1 = quat_from_yaw(torch.tensor(float(yaw1))).tolist()
    return torch.tensor(xyz(p0, z0) + q0 + xyz(p1, z1) + q1, dtype=torch.float32)


def random_batch(cfg: TransporterConfig, B: int, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    H, W = cfg.image_shape
    actions = []
    for _ in range(B):
        p0 = torch.randint(4, H - 4, (1,), generator=g).item(), torch.randint(4, W - 4, (1,), generator=g).item()
        p1 = torch.randint(4, H - 4, (1,), generator=g).item(), torch.randint(4, W - 4, (1,), generator=g).item()
        y0, y1 = (torch.rand(2, generator=g) * 2 * math.pi - math.pi).tolist()
        actions.append(make_action(p0, y0, p1, y1, cfg.pixel_size))
    return {
        "observation.images.color": torch.rand(B, 3, H, W, generator=g),
        "observation.heightmap": torch.rand(B, 1, H, W, generator=g) * 30.0,
        "action": torch.stack(actions),
    }


# --------------------------------------------------------------------------------------
# Config
# --------------------------------------------------------------------------------------


def test_config_registered_with_paper_defaults():
    cfg = TransporterConfig(device="cpu")
    assert PreTrainedConfig.get_choice_class("transporter") is TransporterConfig
    assert cfg.type == "transporter"
    assert cfg.push_to_hub is False
    assert set(cfg.normalization_mapping.values()) == {NormalizationMode.IDENTITY}
    assert cfg.observation_delta_indices is None and cfg.action_delta_indices is None
    assert cfg.reward_delta_indices is None
    opt = cfg.get_optimizer_preset()
    assert opt.lr == 1e-4 and opt.grad_clip_norm == 0.0
    assert cfg.get_scheduler_preset() is None
    assert (cfg.n_rotations, cfg.crop_size, cfg.width_divisor, cfg.image_shape) == (36, 64, 1, (320, 160))
    assert cfg.aug_rotation_std_deg == 60.0
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="aug_rotation_std_deg"):
            TransporterConfig(device="cpu", aug_rotation_std_deg=bad)


def test_resnet43_8s_paper_parameter_counts():
    for d, n in ((1, 9_833_203), (3, 9_833_433)):
        assert sum(p.numel() for p in ResNet43_8s(6, d).parameters()) == n


def _feats(color=(3, 320, 160), height=(1, 320, 160), action=(14,)):
    inp = {}
    if color:
        inp["observation.images.color"] = PolicyFeature(type=FeatureType.VISUAL, shape=color)
    if height:
        inp["observation.heightmap"] = PolicyFeature(type=FeatureType.VISUAL, shape=height)
    return inp, {"action": PolicyFeature(type=FeatureType.ACTION, shape=action)}


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(color=None), "observation.images.color"),
        (dict(height=None), "observation.heightmap"),
        (dict(color=(3, 240, 160)), "observation.images.color"),
        (dict(height=(1, 320, 320)), "observation.heightmap"),
        (dict(action=(7,)), "action"),
    ],
)
def test_validate_features_errors_name_the_feature(kw, match):
    inp, out = _feats(**kw)
    cfg = TransporterConfig(device="cpu", input_features=inp, output_features=out)
    with pytest.raises(ValueError, match=match):
        cfg.validate_features()


@pytest.mark.parametrize("kw, match", [
    (dict(height_unit="cm"), "height_unit: expected 'mm' or 'm'"),
    (dict(bounds=(0.25, 0.75)), "bounds: expected 6 numbers"),
    (dict(pixel_size=0.0), "pixel_size: expected metres > 0"),
    (dict(pixel_size=0.0031), "323x161 image; .* needs both sides multiples of 8"),
])
def test_every_map_policy_checks_its_map_fields_with_one_message(kw, match):
    """The Transporter, ConvMLP and Form2Fit share the map fields' checks (map_inputs.MapPolicyConfig);
    ConvMLP's strided layers need no multiple of 8, only sides >= 16."""
    from lerobot_transporter.baselines.configuration_conv_mlp import ConvMlpConfig
    from lerobot_transporter.baselines.configuration_form2fit import Form2FitConfig

    for cls in (TransporterConfig, Form2FitConfig, ConvMlpConfig):
        if cls is ConvMlpConfig and "pixel_size" in kw and kw["pixel_size"] > 0:
            cls(device="cpu", **kw)  # 323 x 161 is fine for ConvMLP
            with pytest.raises(ValueError, match="20x10 image; conv_mlp needs both sides >= 16"):
                cls(device="cpu", pixel_size=0.05)
            continue
        with pytest.raises(ValueError, match=match):
            cls(device="cpu", **kw)


def test_a_batch_action_of_the_wrong_shape_is_refused_naming_the_policy_and_the_layout():
    from lerobot_transporter.policy.map_inputs import action_from_batch

    assert action_from_batch({"action": torch.zeros(2, 1, 14)}, "conv_mlp", 2).shape == (2, 14)
    with pytest.raises(KeyError, match="conv_mlp: the batch has no 'action'"):
        action_from_batch({"observation.heightmap": torch.zeros(2)}, "conv_mlp", 2)
    with pytest.raises(ValueError, match=r"form2fit: 'action' has shape \(2, 7\); expected \(2, 14\) \(pick xyz"):
        action_from_batch({"action": torch.zeros(2, 7)}, "form2fit", 2)


def test_validate_features_accepts_env_layout():
    inp, out = _feats(height=(320, 160))
    inp["observation.heightmap"] = PolicyFeature(type=FeatureType.STATE, shape=(320, 160))
    TransporterConfig(device="cpu", input_features=inp, output_features=out).validate_features()


def test_wrong_action_length_in_batch():
    cfg = tiny_config()
    policy = TransporterPolicy(cfg)
    batch = random_batch(cfg, 2)
    batch["action"] = batch["action"][:, :7]
    with pytest.raises(ValueError, match="action"):
        policy(batch)


# --------------------------------------------------------------------------------------
# Labels
# --------------------------------------------------------------------------------------


def test_label_round_trip_full_size():
    rng = np.random.default_rng(0)
    n = 200
    ps = 0.003125
    xy0 = np.stack([rng.uniform(0.25, 0.75 - ps, n), rng.uniform(-0.5, 0.5 - ps, n)], 1)
    xy1 = np.stack([rng.uniform(0.25, 0.75 - ps, n), rng.uniform(-0.5, 0.5 - ps, n)], 1)
    yaw0, yaw1 = rng.uniform(-math.pi, math.pi, n), rng.uniform(-math.pi, math.pi, n)
    q0, q1 = quat_from_yaw(torch.tensor(yaw0)), quat_from_yaw(torch.tensor(yaw1))
    action = torch.cat([torch.tensor(xy0), torch.zeros(n, 1), q0, torch.tensor(xy1), torch.zeros(n, 1), q1], 1)
    p0, p1, rot = action_to_labels(action, BOUNDS, ps, (320, 160), 36)
    height = torch.full((n, 320, 160), 0.02, dtype=torch.float64)
    out = labels_to_action(p0, p1, rot, height, BOUNDS, ps, 36).double()
    assert (out[:, 0:2] - action[:, 0:2]).abs().max() <= ps / 2 + 1e-9
    assert (out[:, 7:9] - action[:, 7:9]).abs().max() <= ps / 2 + 1e-9
    assert torch.allclose(out[:, 2], torch.full((n,), 0.02, dtype=torch.float64))
    assert torch.allclose(out[:, 3:7], torch.tensor([0.0, 0, 0, 1], dtype=torch.float64).expand(n, 4))
    # place yaw relative to the pick yaw, within half a bin (5 deg)
    rel = yaw_from_quat(out[:, 10:14]) - torch.tensor(yaw1 - yaw0)
    rel = torch.atan2(torch.sin(rel), torch.cos(rel))
    assert rel.abs().max() <= math.radians(5) + 1e-6


def test_label_bin_sign_convention():
    # place yaw 30 deg less than the pick yaw -> bin +3 (theta = yaw_pick - yaw_place)
    a = make_action((10, 10), math.radians(50), (20, 20), math.radians(20), 0.003125)
    _, _, rot = action_to_labels(a, BOUNDS, 0.003125, (320, 160), 36)
    assert rot.item() == 3


def _l_blob(H, W, centre, yaw):
    """Binary (H, W) L-shaped blob (chiral, no symmetry) rotated by ``yaw`` about ``centre``
    (row, col); yaw about world +z is a rotation in the (col, row) = (x, y) plane."""
    rows, cols = torch.meshgrid(torch.arange(H, dtype=torch.float64), torch.arange(W, dtype=torch.float64),
                                indexing="ij")
    dx, dy = cols - centre[1], rows - centre[0]
    c, s = math.cos(yaw), math.sin(yaw)
    u, v = c * dx + s * dy, -s * dx + c * dy  # local coordinates R(-yaw) (p - centre)
    long_bar = (u >= -4) & (u <= 16) & (v >= -4) & (v <= 2)
    short_bar = (u >= -4) & (u <= 2) & (v >= -4) & (v <= 10)
    return (long_bar | short_bar).float()


@pytest.mark.parametrize("yaw_pick, yaw_place", [(30, -40), (0, 90), (-75, 17), (12, 155)])
def test_rotation_sign_identity_features(yaw_pick, yaw_place):
    """Ravens §6.8: identity features (raw normalised pixels) for both streams; the rotated
    crop around the pick must match the goal image at the labelled place pixel and bin."""
    H, W, n, crop = 320, 160, 36, 64
    p0, p1 = (120, 60), (210, 100)
    a0, a1 = math.radians(yaw_pick), math.radians(yaw_place)
    start = torch.zeros(1, 6, H, W)
    goal = torch.zeros(1, 6, H, W)
    for img, p, yaw in ((start, p0, a0), (goal, p1, a1)):
        blob = _l_blob(H, W, p, yaw)
        img[0, :3] = blob * 0.8
        img[0, 3:] = blob * 0.04
    action = make_action(p0, a0, p1, a1, 0.003125).unsqueeze(0)
    lp0, lp1, lbin = action_to_labels(action, BOUNDS, 0.003125, (H, W), n)
    assert tuple(lp0[0].tolist()) == p0 and tuple(lp1[0].tolist()) == p1
    pad = crop // 2
    key = pad_and_normalize(goal, pad, pad)
    crops = rotated_crops(pad_and_normalize(start, pad, pad), lp0, n, crop, pad)
    kernel = torch.nn.functional.pad(crops, (0, 1, 0, 1))
    score = correlate_fft(key.double(), kernel.double())[0]  # (n, H, W)
    k, r, c = np.unravel_index(int(score.argmax()), score.shape)
    assert (k, r, c) == (lbin.item(), *p1)
    wrong = (-lbin.item()) % n
    if wrong != lbin.item():
        assert score[wrong].max() < score[lbin.item()].max()


# --------------------------------------------------------------------------------------
# Correlation
# --------------------------------------------------------------------------------------


def test_fast_correlations_match_reference():
    g = torch.Generator().manual_seed(0)
    key = torch.randn(3, 3, 48, 40, generator=g)
    kernel = torch.randn(3, 5, 3, 17, 17, generator=g)
    ref = correlate_reference(key, kernel)
    assert ref.shape == (3, 5, 32, 24)
    scale = ref.abs().max()
    for fn in (correlate_fft, correlate_grouped):
        assert (fn(key, kernel) - ref).abs().max() <= 1e-4 * scale


def test_fft_correlation_gradients_match_reference():
    """The FFT correlation's hand-written backward gives autograd's gradients of the
    straightforward loop (float64 gradcheck, then float32 against the reference)."""
    g = torch.Generator().manual_seed(1)
    key = torch.randn(2, 2, 12, 10, generator=g, dtype=torch.float64, requires_grad=True)
    kernel = torch.randn(2, 3, 2, 5, 4, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(correlate_fft, (key, kernel))
    key32 = torch.randn(2, 3, 40, 32, generator=g).requires_grad_()
    ker32 = torch.randn(2, 4, 3, 9, 9, generator=g).requires_grad_()
    weight = torch.randn(2, 4, 32, 24, generator=g)
    grads = []
    for fn in (correlate_reference, correlate_fft):
        (fn(key32, ker32) * weight).sum().backward()
        grads.append((key32.grad.clone(), ker32.grad.clone()))
        key32.grad = ker32.grad = None
    for ref, fast in zip(grads[0], grads[1]):
        assert (fast - ref).abs().max() <= 1e-4 * ref.abs().max()


def test_transport_implementations_agree_in_policy():
    cfg = tiny_config()
    policy = TransporterPolicy(cfg)
    raw, _ = policy.inputs(random_batch(cfg, 2))
    p0 = torch.tensor([[10, 5], [60, 30]])
    with torch.no_grad():
        ref = policy.transport(raw, p0, correlation="reference")
        for name in ("fft", "grouped"):
            out = policy.transport(raw, p0, correlation=name)
            assert (out - ref).abs().max() <= 1e-4 * ref.abs().max().clamp_min(1.0)


# --------------------------------------------------------------------------------------
# Policy
# --------------------------------------------------------------------------------------


def test_batch_losses_equal_single_samples():
    cfg = tiny_config()
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg).train()
    batch = random_batch(cfg, 3)
    with torch.no_grad():
        loss, info = policy(batch)
        singles = [policy({k: v[i : i + 1] for k, v in batch.items()}) for i in range(3)]
    assert isinstance(info["loss_pick"], float) and isinstance(info["loss_place"], float)
    assert loss.item() == pytest.approx(np.mean([s[0].item() for s in singles]), rel=1e-4)
    assert info["loss_pick"] == pytest.approx(np.mean([s[1]["loss_pick"] for s in singles]), rel=1e-4)
    assert info["loss_place"] == pytest.approx(np.mean([s[1]["loss_place"] for s in singles]), rel=1e-4)


def test_select_action_env_and_dataset_layouts():
    cfg = tiny_config()
    policy = TransporterPolicy(cfg)
    batch = random_batch(cfg, 2)
    batch["observation.heightmap"] = torch.full_like(batch["observation.heightmap"], 20.0)  # 20 mm
    a_ds = policy.select_action(batch)
    env_batch = dict(batch, **{"observation.heightmap": batch["observation.heightmap"][:, 0]})
    a_env = policy.select_action(env_batch)
    assert a_ds.shape == (2, 14) and a_ds.dtype == torch.float32
    assert torch.equal(a_ds, a_env)
    assert torch.allclose(a_ds[:, 2], torch.tensor(0.02)) and torch.allclose(a_ds[:, 9], torch.tensor(0.02))
    assert torch.allclose(a_ds[:, 3:7], torch.tensor([0.0, 0, 0, 1]))
    assert torch.allclose(a_ds[:, 10:14].norm(dim=1), torch.ones(2))
    assert policy.predict_action_chunk(batch).shape == (2, 1, 14)
    policy.reset()


def test_augmentation_moves_labels_with_image_and_is_seeded():
    H, W = 80, 40
    raw = torch.zeros(2, 6, H, W)
    p0 = torch.tensor([[20, 10], [50, 30]])
    p1 = torch.tensor([[60, 30], [15, 8]])
    for b in range(2):
        raw[b, 0, p0[b, 0] - 1 : p0[b, 0] + 2, p0[b, 1] - 1 : p0[b, 1] + 2] = 1.0
        raw[b, 1, p1[b, 0] - 1 : p1[b, 0] + 2, p1[b, 1] - 1 : p1[b, 1] + 2] = 1.0
    torch.manual_seed(3)
    img, q0, q1 = perturb(raw, p0, p1)
    torch.manual_seed(3)
    img2, q0b, q1b = perturb(raw, p0, p1)
    assert torch.equal(img, img2) and torch.equal(q0, q0b) and torch.equal(q1, q1b)
    assert not torch.equal(img, raw)
    for b in range(2):
        assert 0 <= q0[b, 0] < H and 0 <= q0[b, 1] < W and 0 <= q1[b, 0] < H and 0 <= q1[b, 1] < W
        assert img[b, 0, q0[b, 0], q0[b, 1]] == 1.0
        assert img[b, 1, q1[b, 0], q1[b, 1]] == 1.0
    assert set(img.unique().tolist()) <= {0.0, 1.0}  # nearest neighbour, zero border


def test_tiny_model_overfits_one_sample():
    cfg = tiny_config(lr=3e-3)
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg).train()
    batch = random_batch(cfg, 1, seed=1)
    p0, p1, rot = policy.labels(batch["action"], 1)
    opt = cfg.get_optimizer_preset().build(policy.get_optim_params())
    first = None
    for _ in range(60):
        loss, _ = policy(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        first = loss.item() if first is None else first
    assert loss.item() < 0.3 * first
    action = policy.select_action(batch)
    q0, q1, qrot = policy.labels(action, 1)
    assert torch.equal(q0, p0) and torch.equal(q1, p1) and torch.equal(qrot, rot)


def test_save_load_round_trip_bit_exact(tmp_path):
    cfg = tiny_config()
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg)
    policy.save_pretrained(tmp_path)
    loaded = TransporterPolicy.from_pretrained(tmp_path)
    assert loaded.config.width_divisor == 16 and loaded.config.pixel_size == 0.0125
    sd0, sd1 = policy.state_dict(), loaded.state_dict()
    assert sd0.keys() == sd1.keys() and all(torch.equal(sd0[k], sd1[k]) for k in sd0)
    batch = random_batch(cfg, 2)
    assert torch.equal(policy.select_action(batch), loaded.select_action(batch))
    policy.train(), loaded.train()
    with torch.no_grad():
        assert torch.equal(policy(batch)[0], loaded(batch)[0])


def test_processors_keep_default_step_names():
    from lerobot_transporter.policy.processor_transporter import make_transporter_pre_post_processors

    cfg = tiny_config()
    cfg.validate_features()
    pre, post = make_transporter_pre_post_processors(cfg)
    names = [type(s).__name__ for s in pre.steps]
    assert names == ["RenameObservationsProcessorStep", "AddBatchDimensionProcessorStep",
                     "DeviceProcessorStep", "NormalizerProcessorStep"]
    batch = random_batch(cfg, 1)
    obs = {k: v[0] for k, v in batch.items() if k.startswith("observation.")}
    out = pre(obs)
    action = TransporterPolicy(cfg).select_action(out)
    assert post(action).shape == (1, 14)


def test_policy_imports_no_simulator():
    import subprocess
    import sys

    code = (
        "import sys, lerobot_transporter.policy.modeling_transporter, lerobot_transporter.policy.processor_transporter;"
        "bad = [m for m in sys.modules if m == 'pybullet' or m.startswith('lerobot_transporter.envs')];"
        "assert not bad, bad"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_final_observation_frames_carry_no_loss():
    """Frames flagged next.done (the final observation of an episode) are skipped."""
    torch.manual_seed(0)
    cfg = tiny_config(augment=False)
    policy = TransporterPolicy(cfg)
    batch = random_batch(cfg, 3)
    loss_all, _ = policy.forward({**batch, "next.done": torch.tensor([[False], [False], [False]])})
    per, _ = policy.forward({**batch, "next.done": torch.tensor([[False], [False], [False]])}, reduction="none")
    loss_two, info = policy.forward({**batch, "next.done": torch.tensor([[False], [True], [False]])})
    assert info["action_frames"] == 2.0
    assert torch.allclose(loss_two, (per[0] + per[2]) / 2, rtol=1e-5)
    assert not torch.allclose(loss_two, loss_all)


# --------------------------------------------------------------------------------------
# Inference precision and memory layout
# --------------------------------------------------------------------------------------


def test_inference_layout_matches_training_layout():
    """Without autograd the FCNs run channels-last (faster on CPU); same numbers as NCHW."""
    from lerobot_transporter.policy.networks import ResNet43_8s

    torch.manual_seed(0)
    net = ResNet43_8s(6, 3, widths=tuple(max(1, w // 16) for w in (64, 64, 128, 256, 512, 256, 128, 64, 16)))
    x = torch.rand(2, 6, 48, 40)
    y_grad = net(x)  # grad mode: NCHW
    with torch.no_grad():
        y_inf = net(x)
    assert y_inf.is_contiguous() and y_inf.shape == y_grad.shape
    assert (y_inf - y_grad.detach()).abs().max() <= 1e-5 * y_grad.abs().max().clamp_min(1e-6)


def test_bfloat16_inference_runs_the_fcns_in_bfloat16(monkeypatch):
    from lerobot_transporter.policy import precision

    # as on a CPU with native bfloat16 (AMX); tests/test_policy_speedups.py covers the fallback
    monkeypatch.setattr(precision, "cpu_bf16_capability", lambda: (True, "AMX-BF16"))
    with pytest.raises(ValueError, match="inference_dtype"):
        tiny_config(inference_dtype="float16")
    cfg = tiny_config(inference_dtype="bfloat16")
    torch.manual_seed(0)
    policy = TransporterPolicy(cfg).eval()
    seen = []
    policy.attention.register_forward_hook(lambda m, i, o: seen.append(o.dtype))
    batch = random_batch(cfg, 2)
    del batch["action"]
    a16 = policy.select_action(batch)
    assert seen == [torch.bfloat16]
    assert a16.dtype == torch.float32 and a16.shape == (2, 14) and torch.isfinite(a16).all()
    policy.config.inference_dtype = "float32"
    a32 = policy.select_action(batch)
    assert seen[-1] == torch.float32
    # same decisions up to a few pixels (a near-tie can flip an argmax in bfloat16)
    assert (a16[:, [0, 1]] - a32[:, [0, 1]]).abs().max() <= 3 * cfg.pixel_size + 1e-6
