"""The ground-truth state ``observation.environment_state``: its layout (schema.py), the env
option ``include_state`` on every task, the LeRobot env config and the dataset features."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from lerobot_transporter import schema
from lerobot_transporter.envs.tasks import TASKS


def test_schema_stays_free_of_pybullet_and_torch():
    code = ("import sys, lerobot_transporter.schema as s; s.decode_env_state(s.encode_env_state("
            "[[0]*7], [[0]*3], [[0]*3], [True])); print('pybullet' in sys.modules, 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


def test_layout_round_trip_and_padding():
    rng = np.random.default_rng(0)
    n = 5
    poses = rng.normal(size=(n, 7)).astype(np.float32)
    sizes = rng.random((n, 3)).astype(np.float32)
    colors = rng.random((n, 3)).astype(np.float32)
    mask = np.array([True, True, False, True, False])
    flat = schema.encode_env_state(poses, sizes, colors, mask)
    assert flat.dtype == np.float32 and flat.shape == (schema.env_state_dim(n),) == (70,)
    assert len(schema.env_state_names(n)) == 70 and schema.env_state_names(n)[13] == "obj0_mask"
    back = schema.decode_env_state(flat, n)
    np.testing.assert_array_equal(back["mask"], mask)
    np.testing.assert_array_equal(back["poses"][mask], poses[mask])
    np.testing.assert_array_equal(back["sizes"][mask], sizes[mask])
    np.testing.assert_array_equal(back["colors"][mask], colors[mask])
    assert not back["poses"][~mask].any() and not flat.reshape(n, 14)[~mask].any()
    # the documented slices pick the same numbers
    slot = flat.reshape(n, 14)[3]
    np.testing.assert_array_equal(slot[schema.ENV_POS], poses[3, :3])
    np.testing.assert_array_equal(slot[schema.ENV_QUAT], poses[3, 3:])
    assert slot[schema.ENV_MASK] == 1.0
    # batched decode
    assert schema.decode_env_state(np.stack([flat, flat]))["poses"].shape == (2, n, 7)


def test_wrong_length_names_the_layout():
    with pytest.raises(ValueError, match=r"block-insertion layout: 2 objects x 14 = 28 numbers"):
        schema.decode_env_state(np.zeros(42, np.float32), 2, "block-insertion")
    with pytest.raises(ValueError, match="whole number"):
        schema.decode_env_state(np.zeros(30, np.float32))


@pytest.mark.parametrize("task", sorted(TASKS))
def test_env_option_adds_the_state(task):
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401
    from lerobot_transporter.envs import gym_id

    env = gym.make(gym_id(task), heightmap_source="orthographic", include_state=True)
    try:
        obs, info = env.reset(seed=5)
        n = TASKS[task].max_objects
        state = obs[schema.OBS_ENV_STATE]
        assert state.dtype == np.float32 and state.shape == (14 * n,)
        assert env.observation_space.contains(obs)
        d = schema.decode_env_state(state, n, task)
        np.testing.assert_array_equal(d["mask"], info["object_mask"])
        assert d["mask"].sum() >= 1
        np.testing.assert_array_equal(d["poses"], info["object_poses"] * info["object_mask"][:, None])
        np.testing.assert_array_equal(d["sizes"], info["object_sizes"] * info["object_mask"][:, None])
        assert (d["colors"] >= 0).all() and (d["colors"] <= 1).all() and d["colors"][d["mask"]].any()
        assert not state.reshape(n, 14)[~d["mask"]].any()
    finally:
        env.close()


def test_place_red_in_green_state_tells_red_blocks_from_green_bowls():
    """The paper adds colour for this task: red and green bodies are there, by colour."""
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401

    env = gym.make("ravens/place-red-in-green-v1", heightmap_source="orthographic", include_state=True)
    try:
        obs, _ = env.reset(seed=2)
    finally:
        env.close()
    d = schema.decode_env_state(obs[schema.OBS_ENV_STATE], 16)
    rgb = d["colors"][d["mask"]]
    red = (rgb[:, 0] > 0.8) & (rgb[:, 1] < 0.5)
    green = (rgb[:, 1] > 0.5) & (rgb[:, 0] < 0.5) & (rgb[:, 2] < 0.5)
    assert red.any() and green.any()


def test_env_without_option_has_no_state():
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401

    env = gym.make("ravens/block-insertion-v1", heightmap_source="orthographic")
    try:
        obs, _ = env.reset(seed=1)
    finally:
        env.close()
    assert schema.OBS_ENV_STATE not in obs


def test_lerobot_env_config_option():
    pytest.importorskip("lerobot")
    from lerobot.configs.types import FeatureType
    from lerobot.envs.factory import make_env_config
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    cfg = make_env_config("ravens", task="place-red-in-green", include_state=True)
    assert cfg.gym_kwargs["include_state"] is True
    assert cfg.features["environment_state"].type is FeatureType.ENV
    assert cfg.features["environment_state"].shape == (224,)
    assert cfg.features_map["environment_state"] == "observation.environment_state"
    plain = make_env_config("ravens_kitting")
    assert "environment_state" not in plain.features and plain.gym_kwargs["include_state"] is False
    preset = make_env_config("ravens_kitting", include_state=True)
    assert preset.features["environment_state"].shape == (14 * 11,)


def test_dataset_features_with_state():
    from lerobot_transporter.datasets.features import build_features, observation_features

    feats = build_features(2, include_state=True)
    ft = feats[schema.FEATURE_ENV_STATE]
    assert ft["dtype"] == "float32" and ft["shape"] == (28,) and ft["names"] == schema.env_state_names(2)
    assert schema.FEATURE_ENV_STATE not in build_features(2)
    obs = {"pixels": {"color": np.zeros((320, 160, 3), np.uint8)}, "heightmap": np.zeros((320, 160), np.float32),
           "agent_pos": np.zeros(7, np.float32), "environment_state": np.arange(28, dtype=np.float32)}
    frame = observation_features(obs)
    np.testing.assert_array_equal(frame[schema.FEATURE_ENV_STATE], np.arange(28))
    assert set(frame) == set(build_features(2, include_state=True)) & set(frame)
    del obs["environment_state"]
    assert schema.FEATURE_ENV_STATE not in observation_features(obs)


def test_recorded_episode_carries_the_env_state():
    """The recorder's episode frames with ``include_state``: the env's state, frame by frame."""
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401
    from lerobot_transporter.datasets.features import build_features
    from lerobot_transporter.datasets.recorder import simulate_episode

    env = gym.make("ravens/align-box-corner-v1", heightmap_source="orthographic", include_state=True)
    try:
        res = simulate_episode(env, 1_000_000, include_cameras=False)
    finally:
        env.close()
    feats = build_features(2, include_state=True)
    for frame in res.frames:
        assert set(frame) - {"task"} == set(feats)
        state = frame[schema.FEATURE_ENV_STATE]
        assert state.shape == (28,)
        np.testing.assert_array_equal(state.reshape(2, 14)[:, :7], frame["gt.object_poses"].reshape(2, 7))


def test_ravens_record_include_state_writes_the_feature(tmp_path):
    """``record(..., include_state=True)`` (``ravens-record --include-state``): a LeRobot dataset
    whose ``observation.environment_state`` LeRobot reads back as an ENV policy feature."""
    from lerobot.configs.types import FeatureType
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.feature_utils import dataset_to_policy_features

    from lerobot_transporter.datasets.recorder import record

    res = record("block-insertion", 1, tmp_path / "ds", "local/state", heightmap_source="orthographic",
                 include_state=True, pipeline=False, progress=False)
    ds = LeRobotDataset("local/state", root=res.root)
    ft = dataset_to_policy_features(ds.meta.features)[schema.FEATURE_ENV_STATE]
    assert ft.type is FeatureType.ENV and tuple(ft.shape) == (28,)
    frame = ds[0]
    state = frame[schema.FEATURE_ENV_STATE].numpy()
    np.testing.assert_array_equal(state.reshape(2, 14)[:, :7], frame["gt.object_poses"].numpy().reshape(2, 7))


def test_ravens_record_no_maps_keeps_the_state_and_drops_the_maps(tmp_path):
    """``ravens-record --include-state --no-maps``: the same episode (same seed, same state and
    actions) without the top-down maps; without ``--include-state`` it is refused."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_transporter.datasets.recorder import record
    from lerobot_transporter.datasets.writer import RecordingRefused

    kw = dict(heightmap_source="orthographic", include_state=True, pipeline=False, progress=False)
    full = LeRobotDataset("local/s", root=record("block-insertion", 1, tmp_path / "full", "local/s", **kw).root)
    lean = LeRobotDataset("local/s", root=record("block-insertion", 1, tmp_path / "lean", "local/s",
                                                 include_maps=False, **kw).root)
    assert "observation.heightmap" in full.meta.features and "observation.images.color" in full.meta.features
    assert "observation.heightmap" not in lean.meta.features and "observation.images.color" not in lean.meta.features
    assert lean.num_frames == full.num_frames
    for i in range(lean.num_frames):
        for key in (schema.FEATURE_ENV_STATE, "action", "next.done"):
            np.testing.assert_array_equal(lean[i][key].numpy(), full[i][key].numpy())
    with pytest.raises(RecordingRefused, match="--include-state"):
        record("block-insertion", 1, tmp_path / "none", "local/s", heightmap_source="orthographic",
               include_maps=False, pipeline=False, progress=False)
