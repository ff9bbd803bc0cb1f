"""A recorded Ravens dataset works with LeRobot's own tools, as a user of another method would try."""

import os
import subprocess
import sys

import pytest

pytest.importorskip("lerobot")

ENV = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds") / "bi"
    cmd = [sys.executable, "-m", "lerobot_transporter.scripts.record", "--task", "block-insertion", "--episodes", "2",
           "--root", str(root), "--heightmap-source", "orthographic", "--no-progress"]
    proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return root


def test_lerobot_train_act_runs_on_the_dataset(dataset, tmp_path):
    """ACT (a built-in LeRobot policy) trains a few steps: it takes the colour map and
    observation.state, and ignores the height-map array."""
    cmd = [sys.executable, "-m", "lerobot.scripts.lerobot_train", "--dataset.repo_id=local/ravens_block-insertion",
           f"--dataset.root={dataset}", "--policy.type=act", "--policy.pretrained_backbone_weights=null",
           "--policy.dim_model=64", "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1", "--policy.chunk_size=1",
           "--policy.n_action_steps=1", "--policy.device=cpu", "--policy.push_to_hub=false", "--num_workers=0",
           "--steps=2", "--batch_size=2", "--env_eval_freq=0", "--wandb.enable=false", f"--output_dir={tmp_path / 'out'}"]
    proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    assert (tmp_path / "out" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").exists()


def test_lerobot_diffusion_recipe_trains_and_evaluates_on_ravens(dataset, tmp_path):
    """LeRobot's Diffusion Policy with the ``diffusion-cpu`` recipe's own fields (a horizon its
    U-Net takes, one action per inference, the final frame dropped): 2 lerobot-train steps on the
    recording, then a 1-episode lerobot-eval on the ravens env that acts with it."""
    import json

    from lerobot_transporter.recipes import BASELINE_RECIPES

    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "lerobot.scripts.lerobot_train", "--dataset.repo_id=local/ravens_block-insertion",
           f"--dataset.root={dataset}", *BASELINE_RECIPES["diffusion-cpu"].policy_flags(), "--policy.device=cpu",
           "--num_workers=0", "--steps=2", "--batch_size=2", "--env_eval_freq=0", "--wandb.enable=false",
           f"--output_dir={out}"]
    proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    ckpt = out / "checkpoints" / "last" / "pretrained_model"
    cmd = [sys.executable, "-m", "lerobot.scripts.lerobot_eval", f"--policy.path={ckpt}", "--env.type=ravens",
           "--env.task=block-insertion", "--env.heightmap_source=orthographic", "--eval.n_episodes=1",
           "--eval.batch_size=1", "--policy.device=cpu", f"--output_dir={tmp_path / 'eval'}"]
    proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1


def test_lerobot_dataset_viz_writes_rrd(dataset, tmp_path):
    cmd = [sys.executable, "-m", "lerobot.scripts.lerobot_dataset_viz", "--repo-id", "local/ravens_block-insertion",
           "--root", str(dataset), "--episode-index", "0", "--save", "1", "--output-dir", str(tmp_path)]
    proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rrd = list(tmp_path.glob("*.rrd"))
    assert len(rrd) == 1 and rrd[0].stat().st_size > 10_000
