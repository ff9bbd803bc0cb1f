"""benchmarks/failure_analysis.py: each step is classified by what happened, the pick search
covers the suction cup's radius, the summary counts per step, and a run end to end on one episode
with an untrained policy writes its report."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def fa():
    return load_benchmark("failure_analysis")


def test_outcomes(fa):
    assert fa.classify(0.5, "", True) == "rewarded"
    assert fa.classify(0.0, "pick outside the workspace", None) == "refused"
    assert fa.classify(0.0, "", False) == "pick missed"
    assert fa.classify(0.0, "", True) == "place wrong"
    assert fa.classify(0.0, "", None) == "place wrong"  # a push that earned nothing


def test_bodies_near_searches_the_cup_radius_and_stays_on_the_map(fa):
    bounds = np.array([[0.0, 0.5], [0.0, 1.0], [0.0, 0.3]])
    seg = np.zeros((320, 160), np.int32)
    seg[100, 50] = 7  # one pixel of body 7 at (row 100, col 50) = (x 0.15625, y 0.3125)
    px = 0.003125
    assert fa.bodies_near(seg, bounds, px, (50 * px, 100 * px)) == {0, 7}
    assert 7 in fa.bodies_near(seg, bounds, px, (53 * px, 100 * px))  # 3 px off: still under the cup
    assert 7 not in fa.bodies_near(seg, bounds, px, (54 * px, 100 * px))
    assert fa.bodies_near(seg, bounds, px, (-1.0, -1.0)) == set()


def test_summary_counts_by_step(fa):
    eps = [{"outcomes": ["rewarded", "place wrong", "rewarded"], "total_reward": 1.0,
            "first": {"pick_error_mm": 10.0, "place_error_mm": 30.0, "place_yaw_error_deg": 5.0, "same_object": True,
                      "place_given_pick_error_mm": 4.0}},
           {"outcomes": ["pick missed", "refused"], "total_reward": 0.0,
            "first": {"pick_error_mm": 50.0, "place_error_mm": 70.0, "place_yaw_error_deg": 15.0, "same_object": False,
                      "place_given_pick_error_mm": None}}]  # pick on no goal object
    s = fa.summarize(eps)
    assert s["completed"] == 1 and s["mean_total_reward"] == 0.5
    assert s["by_step"][0] == {"rewarded": 1, "refused": 0, "pick missed": 1, "place wrong": 0}
    assert s["by_step"][2] == {"rewarded": 1, "refused": 0, "pick missed": 0, "place wrong": 0}
    assert s["outcomes"] == {"rewarded": 2, "refused": 1, "pick missed": 1, "place wrong": 1}
    assert s["first_action"] == {"pick_error_mm": 30.0, "place_error_mm": 50.0, "place_yaw_error_deg": 10.0,
                                 "place_given_pick_error_mm": 4.0, "same_object_as_oracle": 1}
    assert s["reward_per_episode"] == {"gained": None, "lost": None, "steps_lowering": None}  # older reports


def test_summary_splits_reward_gained_and_lost(fa):
    eps = [{"outcomes": ["rewarded", "place wrong", "rewarded"], "rewards": [0.5, -0.25, 0.25], "total_reward": 0.5},
           {"outcomes": ["rewarded", "place wrong"], "rewards": [0.25, 0.0], "total_reward": 0.25}]
    s = fa.summarize(eps)
    assert s["reward_per_episode"] == {"gained": 0.5, "lost": 0.125, "steps_lowering": 0.5}
    assert s["first_action"]["pick_error_mm"] is None  # no first action recorded: nothing made up


def test_one_episode_end_to_end(fa, tmp_path):
    pytest.importorskip("lerobot")
    from lerobot_transporter.policy.configuration_transporter import TransporterConfig
    from lerobot_transporter.policy.modeling_transporter import TransporterPolicy

    ckpt = tmp_path / "pretrained_model"
    TransporterPolicy(TransporterConfig(width_divisor=16)).save_pretrained(ckpt)
    out = tmp_path / "failures.md"
    fa.main(["--checkpoint", str(ckpt), "--task", "block-insertion", "--episodes", "1", "--out", str(out)])
    report = json.loads(out.with_suffix(".json").read_text())
    (ep,) = report["episodes"]
    assert ep["seed"] == 1000 and 1 <= len(ep["outcomes"]) <= 3 and ep["first"] is not None
    assert sum(report["summary"]["outcomes"].values()) == len(ep["outcomes"])
    assert len(ep["rewards"]) == len(ep["outcomes"]) and math.isclose(sum(ep["rewards"]), ep["total_reward"], abs_tol=1e-5)
    assert "| step | episodes | rewarded | refused | pick missed | place wrong |" in out.read_text()
    with pytest.raises(SystemExit):
        fa.main(["--checkpoint", str(tmp_path), "--task", "block-insertion"])  # no config.json there


def test_place_given_pick_error_is_zero_for_the_oracle(fa):
    """The stochastic oracle's place is the one its own pick implies, wherever on the block it
    picks; moving the place 2 cm moves the error 2 cm; a pick off the goal's object has none."""
    import gymnasium as gym
    import numpy as np

    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.schema import decode_action

    env = gym.make(gym_id("block-insertion"), heightmap_source="orthographic")
    try:
        env.reset(seed=3)
        u = env.unwrapped
        pick, place = decode_action(np.asarray(u.oracle_action()))
        (body, _), = u.ravens_task.goals[0].objects
        assert fa.place_given_pick_error(u, pick, place, {body}) == pytest.approx(0.0, abs=1e-6)
        place.position[0] += 0.02
        assert fa.place_given_pick_error(u, pick, place, {body}) == pytest.approx(0.02, abs=1e-6)
        assert fa.place_given_pick_error(u, pick, place, set()) is None
    finally:
        env.close()


def test_state_policy_episode(fa, tmp_path):
    """A GT-State policy acts on the env's ground-truth state (the env is built with it)."""
    pytest.importorskip("lerobot")
    from lerobot_transporter.baselines.configuration_gt_state_mlp import GtStateMlpConfig
    from lerobot_transporter.baselines.modeling_gt_state_mlp import GtStateMlpPolicy

    ckpt = tmp_path / "pretrained_model"
    GtStateMlpPolicy(GtStateMlpConfig(task="block-insertion", hidden_dims=(8,))).save_pretrained(ckpt)
    out = tmp_path / "failures.md"
    fa.main(["--checkpoint", str(ckpt), "--task", "block-insertion", "--episodes", "1", "--out", str(out)])
    (ep,) = json.loads(out.with_suffix(".json").read_text())["episodes"]
    assert ep["first"] is not None and "place_given_pick_error_mm" in ep["first"]


def test_a_sampling_policy_gives_the_same_episodes_whatever_ran_before(fa, tmp_path):
    """The GT-State MLP draws its action from the mixture: each episode is seeded by its own seed,
    so two runs agree even when the process's random state differs between them."""
    pytest.importorskip("lerobot")
    import torch

    from lerobot_transporter.baselines.configuration_gt_state_mlp import GtStateMlpConfig
    from lerobot_transporter.baselines.modeling_gt_state_mlp import GtStateMlpPolicy

    ckpt = tmp_path / "pretrained_model"
    cfg = GtStateMlpConfig(task="block-insertion", hidden_dims=(8,), action_selection="sample")
    GtStateMlpPolicy(cfg).save_pretrained(ckpt)
    runs = []
    for i, seed in enumerate((1, 2)):
        torch.manual_seed(seed)
        out = tmp_path / f"failures_{i}.md"
        fa.main(["--checkpoint", str(ckpt), "--task", "block-insertion", "--episodes", "1", "--out", str(out)])
        runs.append(json.loads(out.with_suffix(".json").read_text())["episodes"])
    assert runs[0] == runs[1]


def test_lerobot_act_takes_lerobot_evals_path_on_the_training_scenes(fa, tmp_path):
    """A LeRobot-native policy (a tiny untrained ACT saved with its processors, as lerobot-train
    saves them) is run through its pre- and post-processors; --split train --seed-step 2 visits
    the scenes of a ravens-record train recording."""
    pytest.importorskip("lerobot")
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    cfg = ACTConfig(
        input_features={"observation.images.color": PolicyFeature(FeatureType.VISUAL, (3, 320, 160)),
                        "observation.state": PolicyFeature(FeatureType.STATE, (7,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (14,))},
        chunk_size=1, n_action_steps=1, use_vae=False, pretrained_backbone_weights=None, dim_model=16,
        n_heads=2, dim_feedforward=32, n_encoder_layers=1, n_decoder_layers=1, device="cpu")
    torch.manual_seed(0)
    ckpt = tmp_path / "pretrained_model"
    ACTPolicy(cfg).save_pretrained(ckpt)
    stats = {"observation.images.color": {"mean": torch.full((3, 1, 1), 0.5), "std": torch.full((3, 1, 1), 0.2)},
             "observation.state": {"mean": torch.zeros(7), "std": torch.ones(7)},
             "action": {"mean": torch.tensor([0.5, 0, 0.05, 0, 0, 0, 1] * 2), "std": torch.full((14,), 0.1)}}
    for pipeline in make_pre_post_processors(cfg, dataset_stats=stats):
        pipeline.save_pretrained(ckpt)
    policy = fa.load_checkpoint(ckpt, "cpu")
    assert fa.native_processors(ckpt, policy) is not None
    out = tmp_path / "failures.md"
    fa.main(["--checkpoint", str(ckpt), "--task", "block-insertion", "--episodes", "2", "--split", "train",
             "--seed", "1000000", "--seed-step", "2", "--out", str(out)])
    eps = json.loads(out.with_suffix(".json").read_text())["episodes"]
    assert [ep["seed"] for ep in eps] == [1000000, 1000002] and all(ep["first"] is not None for ep in eps)
    assert "2 train episodes (seeds 1000000+ in steps of 2" in out.read_text()
    with pytest.raises(SystemExit):
        fa.main(["--checkpoint", str(ckpt), "--task", "block-insertion", "--seed-step", "0"])


def test_this_projects_policies_read_the_maps_without_lerobot_processors(fa, tmp_path):
    pytest.importorskip("lerobot")
    from lerobot_transporter.policy.configuration_transporter import TransporterConfig
    from lerobot_transporter.policy.modeling_transporter import TransporterPolicy

    ckpt = tmp_path / "pretrained_model"
    TransporterPolicy(TransporterConfig(width_divisor=16)).save_pretrained(ckpt)
    assert fa.native_processors(ckpt, fa.load_checkpoint(ckpt, "cpu")) is None
