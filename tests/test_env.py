"""The gymnasium env: oracle success, determinism, bad input (PyBullet, small and fast)."""

import gymnasium as gym
import numpy as np
import pytest

import lerobot_transporter.envs  # noqa: F401  (registers ravens/<task>)
from lerobot_transporter.envs import TASKS, gym_id
from lerobot_transporter.schema import InvalidActionError

from _helpers import run_oracle

BLOCK_TASKS = ["block-insertion", "block-insertion-translation", "block-insertion-sixdof"]


@pytest.mark.parametrize("task", BLOCK_TASKS)
def test_oracle_solves_block_insertion_family(task):
    env = gym.make(gym_id(task), heightmap_source="orthographic")
    try:
        for seed in (0, 2, 4):
            total, steps, info = run_oracle(env, seed)
            assert total == pytest.approx(1.0, abs=1e-6), f"{task} seed {seed}: total reward {total}"
            assert info["is_success"] and steps <= TASKS[task].max_steps
    finally:
        env.close()


def test_observation_schema_and_time_limit():
    env = gym.make(gym_id("block-insertion"), heightmap_source="orthographic")
    obs, info = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    assert obs["pixels"]["color"].dtype == np.uint8 and obs["pixels"]["color"].shape == (320, 160, 3)
    assert obs["heightmap"].dtype == np.float32 and obs["heightmap"].shape == (320, 160)
    # the block is 4 cm tall: somewhere the height map reads about 40 mm
    assert 35 < obs["heightmap"].max() < 45
    assert env.spec.max_episode_steps == 3
    assert isinstance(env.unwrapped.task, str) and isinstance(env.unwrapped.task_description, str)
    assert env.render().shape == (320, 160, 3)
    assert info["object_mask"].sum() == 2 and info["object_poses"].shape == (2, 7)
    env.close()


def test_same_seed_same_episode_bit_identical():
    def episode(seed):
        env = gym.make(gym_id("block-insertion"), heightmap_source="orthographic")
        obs, _ = env.reset(seed=seed)
        frames = [obs]
        act = env.unwrapped.oracle_action()
        obs2, r, *_ = env.step(act)
        frames.append(obs2)
        env.close()
        return frames, act, r

    a, b, c = episode(7), episode(7), episode(9)
    for fa, fb in zip(a[0], b[0]):
        assert np.array_equal(fa["pixels"]["color"], fb["pixels"]["color"])
        assert np.array_equal(fa["heightmap"], fb["heightmap"])
    assert np.array_equal(a[1], b[1]) and a[2] == b[2]
    assert not np.array_equal(a[0][0]["heightmap"], c[0][0]["heightmap"])


def test_bad_actions():
    env = gym.make(gym_id("block-insertion"), heightmap_source="orthographic")
    env.reset(seed=3)
    good = env.unwrapped.oracle_action()
    with pytest.raises(InvalidActionError, match="14 numbers"):
        env.step(good[:10])
    nan = good.copy()
    nan[2] = np.nan
    with pytest.raises(InvalidActionError, match="pick_z"):
        env.step(nan)
    zero_q = good.copy()
    zero_q[3:7] = 0
    with pytest.raises(InvalidActionError, match="pick quaternion"):
        env.step(zero_q)
    outside = good.copy()
    outside[7] = 3.0  # place x far outside the workspace: documented no-op
    before = env.unwrapped.world.object_info()
    obs, reward, terminated, truncated, info = env.step(outside)
    assert reward == 0.0 and "place position" in info["action_error"]
    after = env.unwrapped.world.object_info()
    for k in before:
        assert np.allclose(before[k][0], after[k][0], atol=1e-4)
    env.close()


def test_unknown_task_lists_valid_names():
    with pytest.raises(ValueError, match="block-insertion"):
        gym.make("lerobot_transporter.envs:ravens/block-insertion", task="no-such-task")


def test_place_height_read_off_the_height_map_still_inserts():
    """A policy's place z is the surface under the target pixel (Ravens' Transporter reads it
    off the height map), not where the tip ends; the primitive must not slam the block down."""
    from lerobot_transporter.geometry import xyz_to_pix

    env = gym.make(gym_id("block-insertion"), heightmap_source="orthographic")
    try:
        for seed in (0, 2):
            obs, _ = env.reset(seed=seed)
            action = env.unwrapped.oracle_action().copy()
            row, col = xyz_to_pix(action[7:10])
            action[9] = obs["heightmap"][row, col] / 1000.0
            _, reward, *_ = env.step(action)
            assert reward > 0.99, f"seed {seed}"
    finally:
        env.close()


def test_world_add_parts_validates_and_registers():
    from lerobot_transporter.envs.world import Part, World

    world = World()
    world.reset()
    try:
        with pytest.raises(ValueError, match="Part.kind"):
            world.add_parts(((0.5, 0, 0.1), (0, 0, 0, 1)), (0.1,) * 3, visual=Part("cone", radius=0.1))
        with pytest.raises(ValueError, match="visual is required"):
            world.add_parts(((0.5, 0, 0.1), (0, 0, 0, 1)), (0.1,) * 3, visual=None, collision=Part("box", size=(0.1,) * 3))
        body = world.add_parts(((0.5, 0.0, 0.05), (0, 0, 0, 1)), (0.1, 0.1, 0.1),
                               visual=[Part("box", size=(0.1, 0.1, 0.02)), Part("sphere", radius=0.02, position=(0, 0, 0.03))],
                               collision=Part("box", size=(0.1, 0.1, 0.1)), mass=0.2, name="thing")
        assert world.bodies[body].name == "thing" and world.bodies[body].category == "rigid"
        world.settle()
        assert abs(world.get_pose(body)[0][2] - 0.05) < 2e-3  # rests on the table through its box collision
    finally:
        world.close()
