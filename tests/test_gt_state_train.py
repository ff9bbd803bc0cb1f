"""``lerobot-train --policy.type=gt_state_mlp`` (2 steps) on a tiny dataset carrying
``observation.environment_state``, then ``lerobot-eval`` of the checkpoint (1 episode) in the
env with ``--env.include_state=true``; and the start-up errors without the state."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from lerobot_transporter.schema import ACTION_NAMES, FEATURE_ENV_STATE, env_state_names

from test_gt_state_mlp import block_insertion_batch
from test_policy_train import _train_two_steps

DESCRIPTION = "insert the red L-shaped block into the gray L-shaped fixture"  # block-insertion's


def _make_state_dataset(root, with_state: bool = True):
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "action": {"dtype": "float32", "shape": (14,), "names": ACTION_NAMES},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    }
    if with_state:
        features[FEATURE_ENV_STATE] = {"dtype": "float32", "shape": (28,), "names": env_state_names(2)}
    else:
        features["observation.state"] = {"dtype": "float32", "shape": (7,), "names": None}
    ds = LeRobotDataset.create("local/transporter_tiny", fps=2, features=features, root=root, use_videos=False)
    batch = block_insertion_batch(6)
    for ep in range(2):
        for t in range(3):
            i = 3 * ep + t
            frame = {"action": batch["action"][i].numpy(), "next.done": np.array([t == 2]), "task": DESCRIPTION}
            if with_state:
                frame[FEATURE_ENV_STATE] = batch[FEATURE_ENV_STATE][i].numpy()
            else:
                frame["observation.state"] = np.zeros(7, np.float32)
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()
    return ds


def test_lerobot_train_then_eval(tmp_path):
    pytest.importorskip("pybullet")
    root = tmp_path / "data"
    _make_state_dataset(root)
    ckpt = _train_two_steps(root, tmp_path / "train", ["--policy.type=gt_state_mlp", "--policy.steps=2",
                                                        "--policy.device=cpu"], timeout=900)
    config = json.loads((ckpt / "config.json").read_text())
    assert config["type"] == "gt_state_mlp" and config["task"] == "block-insertion" and config["steps"] == 2

    env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "lerobot.scripts.lerobot_eval", f"--policy.path={ckpt}", "--policy.device=cpu",
           "--env.type=ravens", "--env.task=block-insertion", "--env.heightmap_source=orthographic",
           "--env.include_state=true", "--eval.n_episodes=1", "--eval.batch_size=1",
           "--eval.use_async_envs=false", f"--output_dir={tmp_path / 'eval'}"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert 0.0 <= info["overall"]["avg_sum_reward"] <= 1.0


def test_dataset_without_state_fails_at_start_up(tmp_path):
    """What lerobot-train does first: the policy from the dataset's features."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    from lerobot_transporter.baselines import GtStateMlpConfig

    root = tmp_path / "data"
    _make_state_dataset(root, with_state=False)
    meta = LeRobotDatasetMetadata("local/transporter_tiny", root=root)
    with pytest.raises(ValueError, match=r"missing input feature 'observation\.environment_state'.*"
                                         r"ravens-record --include-state.*--env\.include_state=true"):
        make_policy(GtStateMlpConfig(device="cpu"), ds_meta=meta)


def test_env_without_state_fails_at_the_first_observation():
    """What lerobot-eval does: an env built without include_state gives no state; the policy
    refuses the first observation, before any action, naming the option."""
    import gymnasium as gym
    from lerobot.envs.utils import preprocess_observation

    import lerobot_transporter.envs  # noqa: F401

    from test_gt_state_mlp import make_policy

    policy = make_policy()
    vec = gym.vector.SyncVectorEnv([lambda: gym.make("ravens/block-insertion-v1", heightmap_source="orthographic")])
    try:
        obs, _ = vec.reset(seed=[1000])
    finally:
        vec.close()
    with pytest.raises(KeyError, match=r"observation\.environment_state.*--env\.include_state=true"):
        policy.select_action(preprocess_observation(obs))
