"""The ``gt_state_mlp`` policy: registration, MDN loss, augmentation, actions, bad inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lerobot_transporter import geometry as geo
from lerobot_transporter.baselines import state_labels as sl
from lerobot_transporter.baselines.configuration_gt_state_mlp import GtStateMlpConfig
from lerobot_transporter.baselines.mdn import mdn_nll
from lerobot_transporter.baselines.modeling_gt_state_mlp import GtStateMlpPolicy, task_from_dataset_meta
from lerobot_transporter.schema import FEATURE_ENV_STATE, decode_action

KEY = FEATURE_ENV_STATE


def block_insertion_batch(B: int = 16, seed: int = 0) -> dict[str, torch.Tensor]:
    """A block-insertion-like batch: slot 0 the block, slot 1 the fixture; the action picks the
    block and places it on the fixture at the fixture's yaw."""
    g = torch.Generator().manual_seed(seed)
    state = torch.zeros(B, 2, 14)
    for k, (x, y) in enumerate(((0.4, -0.3), (0.5, 0.1))):
        state[:, k, 0] = x + 0.1 * torch.rand(B, generator=g)
        state[:, k, 1] = y + 0.2 * torch.rand(B, generator=g)
        state[:, k, 2] = 0.02
        yaw = (torch.rand(B, generator=g) - 0.5) * 2 * math.pi
        state[:, k, 5], state[:, k, 6] = torch.sin(yaw / 2), torch.cos(yaw / 2)
        state[:, k, 7:10] = torch.tensor([0.08, 0.08, 0.04])
        state[:, k, 10:13] = torch.tensor([1.0, 0.3, 0.3]) if k == 0 else torch.tensor([0.7, 0.7, 0.7])
        state[:, k, 13] = 1.0
    action = torch.zeros(B, 14)
    action[:, 0:3] = state[:, 0, 0:3]
    action[:, 6] = 1.0
    action[:, 7:10] = state[:, 1, 0:3]
    action[:, 10:14] = state[:, 1, 3:7]
    return {KEY: state.reshape(B, 28), "action": action}


def make_policy(steps: int = 1, **kw) -> GtStateMlpPolicy:
    torch.manual_seed(0)
    return GtStateMlpPolicy(GtStateMlpConfig(task="block-insertion", steps=steps, device="cpu", **kw))


def test_plugin_discovery_registers_the_type():
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    assert "gt_state_mlp" in PreTrainedConfig.get_known_choices()
    assert get_policy_class("gt_state_mlp") is GtStateMlpPolicy
    pre, post = make_pre_post_processors(GtStateMlpConfig(task="block-insertion", device="cpu"))
    assert pre is not None and post is not None


def test_paper_defaults():
    cfg = GtStateMlpConfig(task="block-insertion")
    assert (cfg.hidden_dims, cfg.dropout, cfg.num_gaussians, cfg.temperature) == ((128, 128), 0.1, 26, 2.5)
    assert cfg.lr == 2e-4 and cfg.aug_rotation_std_deg == 60.0
    assert cfg.state_dim == 28 and not cfg.sizes_used and not cfg.colors_used
    assert GtStateMlpConfig(task="place-red-in-green").colors_used
    assert GtStateMlpConfig(task="packing-boxes").sizes_used
    assert GtStateMlpConfig(task="block-insertion", steps=2).step_targets == [
        ("pick_x", "pick_y", "pick_z"), ("place_x", "place_y", "place_z", "yaw")]
    with pytest.raises(ValueError, match="steps"):
        GtStateMlpConfig(steps=4)


@pytest.mark.parametrize("kw, field", [
    (dict(hidden_dims=(0,)), "hidden_dims"), (dict(dropout=-0.1), "dropout"), (dict(num_gaussians=0), "num_gaussians"),
    (dict(temperature=0.0), "temperature"), (dict(action_selection="best"), "action_selection"),
    (dict(aug_rotation_std_deg=-1.0), "aug_rotation_std_deg"), (dict(aug_translation_std=-1.0), "aug_translation_std"),
])  # fmt: skip
def test_config_fields_are_checked(kw, field):
    with pytest.raises(ValueError, match=field):
        GtStateMlpConfig(task="block-insertion", **kw)


def test_mdn_nll_matches_the_reference_formula():
    torch.manual_seed(1)
    B, K, D = 5, 4, 3
    y, mu = torch.randn(B, D), torch.randn(B, K, D)
    var = torch.rand(B, K) + 0.1
    pi = torch.softmax(torch.randn(B, K), -1)
    pdf = torch.exp(-((y[:, None] - mu) ** 2).sum(-1) / (2 * var)) / torch.sqrt((2 * math.pi * var) ** D)
    ref = -torch.log((pdf.clamp(1e-8, 1e8) * pi.clamp(1e-8, 1e8)).sum(-1).clamp(1e-8, 1e8))
    torch.testing.assert_close(mdn_nll(y, torch.log(pi), mu, var), ref)


@pytest.mark.parametrize("steps", [1, 2, 3])
def test_loss_decreases_on_a_fixed_batch(steps):
    policy = make_policy(steps)
    batch = block_insertion_batch()
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    policy.train()
    losses = []
    for _ in range(40):
        loss, info = policy.forward(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert math.isfinite(losses[-1]) and losses[-1] < losses[0] - 1.0, losses[::10]
    assert set(info) == {f"loss_step{i + 1}" for i in range(steps)} | {"action_frames"}


def test_final_frames_get_no_loss():
    policy = make_policy()
    batch = block_insertion_batch(4)
    batch["next.done"] = torch.tensor([False, True, False, True])
    policy.eval()
    per_sample, info = policy.forward(batch, reduction="none")
    assert info["action_frames"] == 2.0 and per_sample[1] == 0 and per_sample[3] == 0 and per_sample[0] != 0


@pytest.mark.parametrize("steps,selection", [(1, "sample"), (2, "mode"), (3, "sample")])
def test_select_action_is_a_valid_14_number_action(steps, selection):
    policy = make_policy(steps, action_selection=selection)
    batch = block_insertion_batch(3)
    action = policy.select_action(batch)
    assert action.shape == (3, 14) and action.dtype == torch.float32 and torch.isfinite(action).all()
    for a in action.numpy():
        pick, place = decode_action(a)
        np.testing.assert_allclose(pick.quaternion, [0, 0, 0, 1])
        assert abs(np.linalg.norm(a[10:14]) - 1) < 1e-5
    one = policy.select_action({KEY: batch[KEY][0]})  # an unbatched state
    assert one.shape == (1, 14)


def test_fixed_heights_when_not_regressed():
    policy = make_policy(1, regress_z=False, action_selection="mode")
    action = policy.select_action(block_insertion_batch(2))
    assert torch.all(action[:, 2] == 0.02) and torch.all(action[:, 9] == 0.02)
    assert policy.config.pose_features == "se2" and policy.nets[0].d_in == 2 * 3


def test_augmentation_moves_state_and_targets_together():
    batch = block_insertion_batch(64, seed=3)
    state, action = batch[KEY], batch["action"]
    bounds = (0.25, 0.75, -0.5, 0.5, 0.0, 0.28)
    angle, trans = sl.sample_augmentation(action[:, 0:2], action[:, 7:9], bounds, math.radians(60), 0.083)
    assert angle.abs().max() > 0.3
    centre = sl.workspace_centre(bounds)
    split = sl.augment_state(sl.split_state(state), angle, trans, centre)
    t = sl.action_targets(action, angle, trans, centre, 0.1)
    poses = split["poses"]
    # the pick is the block, the place is the fixture, before and after the augmentation
    torch.testing.assert_close(torch.stack([t["pick_x"], t["pick_y"]], -1), poses[:, 0, 0:2])
    torch.testing.assert_close(torch.stack([t["place_x"], t["place_y"]], -1), poses[:, 1, 0:2])
    for xy in (poses[:, 0, 0:2], poses[:, 1, 0:2]):  # both stay in the workspace
        assert (xy[:, 0] >= 0.25).all() and (xy[:, 0] <= 0.75).all() and (xy[:, 1].abs() <= 0.5).all()
    # object yaws turn by the augmentation angle; the place yaw relative to the pick does not
    _, _, yaw0 = sl.euler_from_quat(sl.split_state(state)["poses"][:, 1, 3:7])
    _, _, yaw1 = sl.euler_from_quat(poses[:, 1, 3:7])
    torch.testing.assert_close(sl.wrap(yaw1 - yaw0 - angle), torch.zeros(64), atol=1e-5, rtol=0)
    torch.testing.assert_close(t["yaw"], sl.action_targets(action, None, None, centre, 0.1)["yaw"])
    torch.testing.assert_close(t["yaw"], 0.1 * yaw0, atol=1e-5, rtol=0)


def test_euler_helpers_match_geometry():
    rng = np.random.default_rng(0)
    for _ in range(5):
        r, p, y = rng.uniform(-1, 1, 3)
        q = geo.quat_from_euler(r, p, y)
        qt = sl.quat_from_euler(*(torch.tensor(v, dtype=torch.float64) for v in (r, p, y)))
        np.testing.assert_allclose(qt.numpy(), q, atol=1e-12)
        np.testing.assert_allclose([v.item() for v in sl.euler_from_quat(qt)], geo.euler_from_quat(q), atol=1e-9)


def test_missing_state_feature_names_it_and_the_option():
    from lerobot.configs.types import FeatureType, PolicyFeature

    cfg = GtStateMlpConfig(task="block-insertion", device="cpu")
    cfg.input_features = {"observation.images.color": PolicyFeature(type=FeatureType.VISUAL, shape=(3, 320, 160))}
    with pytest.raises(ValueError, match=r"observation\.environment_state") as err:
        GtStateMlpPolicy(cfg)
    assert "--env.include_state=true" in str(err.value) and "ravens-record --include-state" in str(err.value)
    policy = make_policy()
    with pytest.raises(KeyError, match=r"--env\.include_state=true"):
        policy.select_action({"observation.state": torch.zeros(1, 7)})


def test_wrong_state_length_names_the_task_layout():
    from lerobot.configs.types import FeatureType, PolicyFeature

    cfg = GtStateMlpConfig(task="block-insertion", device="cpu")
    cfg.input_features = {KEY: PolicyFeature(type=FeatureType.ENV, shape=(224,))}
    with pytest.raises(ValueError, match=r"block-insertion layout: 2 objects x 14 = 28 numbers"):
        GtStateMlpPolicy(cfg)
    policy = make_policy()
    with pytest.raises(ValueError, match=r"block-insertion layout: 2 objects x 14 = 28.*--env\.task=block-insertion"):
        policy.select_action({KEY: torch.zeros(1, 224)})


def test_task_comes_from_the_dataset_or_must_be_named():
    from types import SimpleNamespace

    import pandas as pd
    from lerobot.configs.types import FeatureType, PolicyFeature

    meta = SimpleNamespace(tasks=pd.DataFrame({"task_index": [0]},
                                              index=["put the red blocks in the green bowls"]))
    assert task_from_dataset_meta(meta) == "place-red-in-green"
    assert task_from_dataset_meta(SimpleNamespace(tasks=pd.DataFrame(index=["tiny"]))) is None
    cfg = GtStateMlpConfig(device="cpu")
    cfg.input_features = {KEY: PolicyFeature(type=FeatureType.ENV, shape=(224,))}
    policy = GtStateMlpPolicy(cfg, dataset_meta=meta)
    assert policy.config.task == "place-red-in-green" and policy.config.colors_used
    cfg = GtStateMlpConfig(device="cpu")
    cfg.input_features = {KEY: PolicyFeature(type=FeatureType.ENV, shape=(28,))}
    with pytest.raises(ValueError, match=r"--policy\.task"):
        GtStateMlpPolicy(cfg)


def test_save_and_reload(tmp_path):
    policy = make_policy(2)
    policy.save_pretrained(tmp_path)
    back = GtStateMlpPolicy.from_pretrained(tmp_path)
    assert back.config.steps == 2 and back.config.task == "block-insertion"
    for a, b in zip(policy.state_dict().values(), back.state_dict().values()):
        assert torch.equal(a, b)
