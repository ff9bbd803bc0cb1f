"""Rerun visualisation of Q-maps: Q-map maths, the .rrd logger (read back with rerun's own
reader), the eval wrapper switch, dataset replay through the CLI and the PNG export. A tiny
TransporterPolicy (FCN widths / 16, 12 rotations) at the full 320 x 160 resolution."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
import pytest
import torch

from lerobot_transporter import schema
from lerobot_transporter.policy import TransporterConfig
from lerobot_transporter.policy.modeling_transporter import TransporterPolicy
from lerobot_transporter.policy.se2_labels import action_to_labels
from lerobot_transporter.viz.qmaps import action_to_pixels, compute_qmaps, compute_qmaps_single, observation_batch

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]
H, W = schema.HEIGHTMAP_SHAPE
N_ROT = 12
ENV = {**os.environ, "HF_HUB_OFFLINE": "1"}


def tiny_policy(seed: int = 0) -> TransporterPolicy:
    torch.manual_seed(seed)
    cfg = TransporterConfig(n_rotations=N_ROT, width_divisor=16, augment=False, device="cpu")
    return TransporterPolicy(cfg).eval()


@pytest.fixture(scope="module")
def policy():
    return tiny_policy()


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory, policy):
    path = tmp_path_factory.mktemp("ckpt") / "pretrained_model"
    policy.save_pretrained(path)
    return path


def random_obs(seed: int = 0):
    rng = np.random.default_rng(seed)
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    height = (rng.random((H, W)) * 30).astype(np.float32)
    return color, height


def read_rrd(path) -> dict[str, list]:
    """entity path -> list of record batches (non-static chunks), with rerun's own reader."""
    from rerun.experimental import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(str(path)).stream():
        if chunk.is_static:
            continue
        out.setdefault(chunk.entity_path.lstrip("/"), []).append(chunk.to_record_batch())
    return out


def column(batches, name) -> list:
    vals = []
    for rb in batches:
        if name in rb.schema.names:
            vals += [v for v in rb.column(name).to_pylist() if v is not None]
    return vals


# ---------------------------------------------------------------------------- Q-maps


def test_qmaps_match_policy_action(policy):
    color, height = random_obs()
    batch = observation_batch(policy, color, height)
    q = compute_qmaps(policy, batch)[0]
    assert q.pick.shape == (H, W) and q.place.shape == (N_ROT, H, W) and q.place_max.shape == (H, W)
    assert q.rotation_scores.shape == (N_ROT,)
    np.testing.assert_allclose(q.pick.sum(), 1.0, rtol=1e-4)
    np.testing.assert_allclose(q.place.sum(), 1.0, rtol=1e-4)
    r, c = q.place_pixel
    np.testing.assert_array_equal(q.rotation_scores, q.place[:, r, c])
    assert q.pick[q.pick_pixel] == q.pick.max()
    assert q.place[q.place_bin, r, c] == q.place.max()
    np.testing.assert_allclose(q.action, policy.select_action(batch)[0].numpy(), atol=1e-6)
    # the action's pixels and bin are the maps' argmaxes
    p0, p1, rot = action_to_labels(torch.as_tensor(q.action)[None], schema.BOUNDS, schema.PIXEL_SIZE, (H, W), N_ROT)
    assert tuple(p0[0].tolist()) == q.pick_pixel and tuple(p1[0].tolist()) == q.place_pixel
    assert int(rot[0]) == q.place_bin
    ap = action_to_pixels(q.action)
    assert ap.pick_pixel == q.pick_pixel and ap.place_pixel == q.place_pixel
    assert np.isclose(np.cos(ap.yaw - q.place_yaw), 1.0, atol=1e-5)


def test_qmaps_place_conditioned_on_given_pick(policy):
    color, height = random_obs(1)
    q = compute_qmaps_single(policy, color, height, pick_pixel=(10, 20))
    assert q.pick_pixel == (10, 20)
    assert q.place.shape == (N_ROT, H, W)


# ---------------------------------------------------------------------------- wrapper switch


def test_wrapper_off_by_default_and_lazy(monkeypatch, tmp_path):
    import gymnasium as gym

    from lerobot_transporter.viz import wrapper

    env = gym.make("CartPole-v1")
    monkeypatch.delenv(wrapper.ENV_VAR, raising=False)
    assert wrapper.maybe_wrap(env) is env
    monkeypatch.setenv(wrapper.ENV_VAR, str(tmp_path / "viz"))
    wrapped = wrapper.maybe_wrap(env)
    assert isinstance(wrapped, wrapper.RerunLoggingWrapper)
    assert not (tmp_path / "viz").exists()  # nothing opened before the first reset
    wrapped.close()
    assert not (tmp_path / "viz").exists()


# ---------------------------------------------------------------------------- live episode -> .rrd


def test_episode_rrd_entities_and_shapes(policy, tmp_path):
    from lerobot_transporter.envs.gym_env import RavensEnv
    from lerobot_transporter.viz.rerun_log import QMapLogger
    from lerobot_transporter.viz.wrapper import RerunLoggingWrapper

    path = tmp_path / "episode.rrd"
    logger = QMapLogger.open("save", path)
    env = RerunLoggingWrapper(RavensEnv("block-insertion", heightmap_source="orthographic"), logger=logger,
                              policy=policy)
    obs, _ = env.reset(seed=1)
    n_steps, done = 0, False
    while not done:  # oracle actions (one step), the tiny policy's Q-maps logged on each frame
        obs, reward, terminated, truncated, info = env.step(env.unwrapped.oracle_action())
        n_steps += 1
        done = terminated or truncated or n_steps >= 3
    env.close()
    logger.close()
    frames = n_steps + 1  # + the final observation
    data = read_rrd(path)
    for p in ("obs/color", "obs/height", "pick/color", "place/color"):
        assert len(column(data[p], "step")) == frames, p
    fmt = column(data["obs/color"], "Image:format")[0][0]
    assert (fmt["height"], fmt["width"]) == (H, W)
    dfmt = column(data["obs/height"], "DepthImage:format")[0][0]
    assert (dfmt["height"], dfmt["width"]) == (H, W)
    assert column(data["obs/height"], "DepthImage:meter")[0] == [1000.0]
    for p in ("pick/heatmap", "place/heatmap"):
        imgs = [f for f in column(data[p], "Image:format") if f]
        assert len(imgs) == n_steps and (imgs[0][0]["height"], imgs[0][0]["width"]) == (H, W)
    for p in ("qmaps/pick", "qmaps/place_max"):
        t = column(data[p], "Tensor:data")
        assert len(t) == n_steps and t[0][0]["shape"] == [H, W] and len(t[0][0]["buffer"]) == H * W
    bars = column(data["qmaps/rotation_scores"], "BarChart:values")
    assert len(bars) == n_steps and bars[0][0]["shape"] == [N_ROT]
    assert len([p for p in column(data["pick/argmax"], "Points2D:positions") if p]) == n_steps
    arrows = [v for v in column(data["place/argmax_yaw"], "Arrows2D:vectors") if v]
    assert len(arrows) == n_steps and np.isclose(np.hypot(*arrows[0][0]), 20.0, atol=1e-3)
    assert len([v for v in column(data["place/action"], "Points2D:positions") if v]) == n_steps
    acts = column(data["action"], "Scalars:scalars")
    assert len(acts) == n_steps and len(acts[0]) == schema.ACTION_DIM
    rewards = column(data["metrics/reward"], "Scalars:scalars")
    assert len(rewards) == n_steps
    assert column(data["metrics/success"], "Scalars:scalars")[-1] == [1.0]  # the oracle succeeds
    assert sorted(column(data["obs/color"], "step")) == list(range(frames))
    assert any("episode 0" in str(t) for t in column(data["log"], "TextLog:text"))


# ---------------------------------------------------------------------------- dataset replay (CLI)


def test_replay_dataset_with_policy(checkpoint, tmp_path):
    root = tmp_path / "ds"
    subprocess.run([sys.executable, "-m", "lerobot_transporter.scripts.record", "--task", "block-insertion",
                    "--episodes", "1", "--root", str(root), "--heightmap-source", "orthographic", "--no-progress"],
                   check=True, env=ENV, capture_output=True, cwd=ROOT)
    from lerobot_transporter.scripts.visualize import main

    out = tmp_path / "replay.rrd"
    assert main(["--dataset-root", str(root), "--episode", "0", "--policy.path", str(checkpoint),
                 "--mode", "save", "--output", str(out)]) == 0
    data = read_rrd(out)
    frames = len(column(data["obs/color"], "step"))
    assert frames >= 2  # >= 1 action frame + the final observation
    acts = column(data["action"], "Scalars:scalars")
    assert len(acts) == frames - 1  # no action is drawn on the final observation
    assert len([v for v in column(data["place/action_yaw"], "Arrows2D:vectors") if v]) == frames - 1
    assert len(column(data["qmaps/pick"], "Tensor:data")) == frames  # Q-maps on every frame
    assert column(data["metrics/success"], "Scalars:scalars")[-1] == [1.0]


# ---------------------------------------------------------------------------- PNG export


def test_png_export_script(tmp_path):
    import cv2

    spec = importlib.util.spec_from_file_location("export_qmaps", ROOT / "scripts" / "export_qmaps.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--random-init", "--tasks", "block-insertion", "--heightmap-source", "orthographic",
                     "--out-dir", str(tmp_path)]) == 0
    img = cv2.imread(str(tmp_path / "block-insertion.png"))
    assert img is not None and img.shape[0] >= 2 * H and img.shape[1] >= 4 * 2 * W
    assert img.std() > 20 and len(np.unique(img.reshape(-1, 3), axis=0)) > 500
    from lerobot_transporter.viz.sidecar import check_sidecar, read_sidecar

    assert check_sidecar(tmp_path / "block-insertion.png") == []  # the numbers its titles show, and its maker
    rec = read_sidecar(tmp_path / "block-insertion.png")
    assert rec["policy"]["random_init"] and rec["heightmap_source"] == "orthographic" and rec["seed"] == 1000
