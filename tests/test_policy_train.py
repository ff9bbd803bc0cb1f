"""``lerobot-train --policy.type=transporter`` smoke run on a tiny synthetic LeRobot dataset
(guide §3.4 features: colour image, height map as a depth image in mm, 14-number action),
then reload of its checkpoint with ``TransporterPolicy.from_pretrained``."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import torch

from lerobot_transporter.schema import ACTION_NAMES

H, W = 80, 40  # 12.5 mm pixels over the Ravens workspace (tiny config)
POLICY_ARGS = ["--policy.type=transporter", "--policy.pixel_size=0.0125", "--policy.crop_size=16",
               "--policy.n_rotations=12", "--policy.width_divisor=16", "--policy.device=cpu"]


def _make_dataset(root, H=H, W=W):
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.images.color": {"dtype": "image", "shape": (H, W, 3), "names": ["height", "width", "channels"]},
        "observation.heightmap": {"dtype": "image", "shape": (H, W, 1), "names": ["height", "width", "channels"],
                                  "info": {"is_depth_map": True, "depth_unit": "mm"}},
        "action": {"dtype": "float32", "shape": (14,), "names": ACTION_NAMES},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.success": {"dtype": "bool", "shape": (1,), "names": None},
    }
    ds = LeRobotDataset.create("local/transporter_tiny", fps=10, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    for length in (1, 2):
        for t in range(length):
            action = np.array([0.4, -0.1, 0.01, 0, 0, 0, 1, 0.6, 0.2, 0.02, 0, 0, 0.3826834, 0.9238795], np.float32)
            action[[0, 7]] += rng.uniform(-0.05, 0.05, 2).astype(np.float32)
            ds.add_frame({
                "observation.images.color": rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
                "observation.heightmap": (rng.random((H, W, 1)) * 40).astype(np.float32),
                "action": action,
                "next.reward": np.array([float(t == length - 1)], np.float32),
                "next.success": np.array([t == length - 1], bool),
                "task": "tiny",
            })
        ds.save_episode()
    ds.finalize()


def _train_two_steps(root, out, policy_args, timeout=300):
    """lerobot-train, 2 steps at batch 2 on the dataset at ``root`` -> the last checkpoint's
    pretrained_model folder (``timeout``: seconds the run may take)."""
    env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "lerobot.scripts.lerobot_train", "--dataset.repo_id=local/transporter_tiny",
           f"--dataset.root={root}", *policy_args, "--num_workers=0", "--steps=2", "--batch_size=2",
           "--env_eval_freq=0", "--save_freq=2", "--log_freq=1", "--wandb.enable=false", f"--output_dir={out}"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    return out / "checkpoints" / "last" / "pretrained_model"


def test_lerobot_train_smoke_and_reload(tmp_path):
    root = tmp_path / "data"
    _make_dataset(root)
    out = tmp_path / "train"
    ckpt = _train_two_steps(root, out, POLICY_ARGS)
    for name in ("config.json", "model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json"):
        assert (ckpt / name).exists(), name

    from lerobot_transporter.policy.modeling_transporter import TransporterPolicy

    policy = TransporterPolicy.from_pretrained(ckpt)
    assert policy.config.width_divisor == 16 and policy.config.image_shape == (H, W)
    assert policy.config.input_features["observation.heightmap"].shape == (1, H, W)
    batch = {"observation.images.color": torch.rand(1, 3, H, W), "observation.heightmap": torch.rand(1, H, W) * 30}
    assert policy.select_action(batch).shape == (1, 14)


def test_lerobot_train_and_eval_with_use_amp(tmp_path):
    """LeRobot's ``--policy.use_amp=true`` (an autocast around training and the eval loop,
    bfloat16 on CPU) works with this policy in lerobot-train and lerobot-eval; on a CPU without
    native bfloat16 the policy runs float32 and says so (policy/precision.py)."""
    import pytest

    pytest.importorskip("pybullet")
    root = tmp_path / "data"
    _make_dataset(root, 320, 160)  # the env's map size, so lerobot-eval can run the checkpoint
    small = ["--policy.type=transporter", "--policy.crop_size=16", "--policy.n_rotations=12",
             "--policy.width_divisor=16", "--policy.device=cpu", "--policy.use_amp=true"]
    ckpt = _train_two_steps(root, tmp_path / "train", small)
    env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "lerobot.scripts.lerobot_eval", f"--policy.path={ckpt}", "--policy.use_amp=true",
           "--env.type=ravens", "--env.task=block-insertion", "--env.heightmap_source=orthographic",
           "--eval.n_episodes=1", "--eval.batch_size=1", "--eval.use_async_envs=false", "--policy.device=cpu",
           f"--output_dir={tmp_path / 'eval'}"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert 0.0 <= info["overall"]["avg_sum_reward"] <= 1.0


# A stand-in for the Hub: huggingface_hub.HfApi's two calls that LeRobot's push uses
# (create_repo, upload_folder; plus the card's validate-yaml request) copy the folder LeRobot prepared into a local directory. The Hub
# itself is not reachable from this machine, so this exercises everything up to the network call.
_FAKE_HUB = r"""
import fnmatch, shutil, sys, types
from pathlib import Path
import huggingface_hub

HUB = Path(sys.argv.pop(1))

def create_repo(self, repo_id, **kw):
    (HUB / repo_id).mkdir(parents=True, exist_ok=True)
    return types.SimpleNamespace(repo_id=repo_id)

def upload_folder(self, repo_id, folder_path, allow_patterns=None, ignore_patterns=None, **kw):
    allow = [allow_patterns] if isinstance(allow_patterns, str) else allow_patterns
    ignore = [ignore_patterns] if isinstance(ignore_patterns, str) else (ignore_patterns or [])
    for f in Path(folder_path).rglob("*"):
        rel = f.relative_to(folder_path).as_posix()
        if f.is_file() and (allow is None or any(fnmatch.fnmatch(rel, p) for p in allow)) \
                and not any(fnmatch.fnmatch(rel, p) for p in ignore):
            (HUB / repo_id / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(f, HUB / repo_id / rel)
    url = types.SimpleNamespace(url=f"https://huggingface.co/{repo_id}")
    return types.SimpleNamespace(repo_url=url, commit_url=url.url, oid="local")

huggingface_hub.HfApi.create_repo = create_repo
huggingface_hub.HfApi.upload_folder = upload_folder
# the model card's metadata check is a Hub API call too (validate-yaml)
huggingface_hub.RepoCard.validate = lambda self, repo_type=None: None
from lerobot.scripts.lerobot_train import main
sys.argv[0] = "lerobot-train"
main()
"""


def test_lerobot_train_push_to_hub_uses_lerobots_push(tmp_path):
    """``--policy.push_to_hub=true --policy.repo_id=...``: LeRobot's own push uploads a folder
    that loads back as the same policy (weights, config, both processors, model card)."""
    root = tmp_path / "data"
    _make_dataset(root)
    out, hub = tmp_path / "train", tmp_path / "hub"
    env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    cmd = [sys.executable, "-c", _FAKE_HUB, str(hub), "--dataset.repo_id=local/transporter_tiny",
           f"--dataset.root={root}", *POLICY_ARGS, "--policy.push_to_hub=true", "--policy.repo_id=alice/transporter_tiny",
           "--num_workers=0", "--steps=1", "--batch_size=1", "--env_eval_freq=0", "--save_freq=1",
           "--wandb.enable=false", f"--output_dir={out}"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    assert "Model pushed to https://huggingface.co/alice/transporter_tiny" in proc.stdout + proc.stderr
    pushed = hub / "alice/transporter_tiny"
    for name in ("config.json", "model.safetensors", "train_config.json", "README.md",
                 "policy_preprocessor.json", "policy_postprocessor.json"):
        assert (pushed / name).is_file(), name
    assert "transporter" in (pushed / "README.md").read_text()

    from safetensors.torch import load_file

    from lerobot_transporter.policy.modeling_transporter import TransporterPolicy

    local = load_file(out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors")
    remote = load_file(pushed / "model.safetensors")
    assert local.keys() == remote.keys() and all(torch.equal(local[k], remote[k]) for k in local)
    policy = TransporterPolicy.from_pretrained(pushed)  # what --policy.path=alice/... downloads
    assert policy.config.repo_id == "alice/transporter_tiny" and policy.config.image_shape == (H, W)
