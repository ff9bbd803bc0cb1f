"""align-box-corner: the four corner targets, the reward, the scene and the oracle."""

import gymnasium as gym
import numpy as np
import pytest

import lerobot_transporter.envs  # noqa: F401  (registers ravens/<task>)
from lerobot_transporter import geometry as g
from lerobot_transporter.envs.tasks.align_box_corner import (
    AlignBoxCorner,
    corner_targets,
    marker_boxes,
)

from _helpers import SceneEnv, oracle_failures, run_oracle, scene_state

TASK = "ravens/align-box-corner-v1"


@pytest.fixture(scope="module")
def scene():
    env = SceneEnv(AlignBoxCorner)
    yield env
    env.world.close()


def _box_corners(pose, size):
    half = np.asarray(size[:2]) / 2
    local = np.array([[sx * half[0], sy * half[1], 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    return g.transform_points(local, pose)[:, :2]


@pytest.mark.parametrize("size", [(0.05, 0.15, 0.03), (0.12, 0.07, 0.01), (0.1, 0.1, 0.06)])
def test_each_target_puts_a_box_corner_on_the_marker_corner(size):
    marker = (np.array([0.5, 0.1, 0.0]), g.quat_from_yaw(0.7))
    corner = g.transform_points(np.array([[size[0] / 2, size[1] / 2, 0.0]]), marker)[0, :2]
    inv = g.pose_invert(marker)
    for target in corner_targets(marker, size):
        corners = _box_corners(target, size)
        assert np.min(np.linalg.norm(corners - corner, axis=1)) < 1e-9
        # the box lies inside the L (on the -x, -y side of both bars), in the marker frame
        local = g.transform_points(np.column_stack([corners, np.zeros(4)]), inv)
        assert np.all(local[:, 0] <= size[0] / 2 + 1e-9) and np.all(local[:, 1] <= size[1] / 2 + 1e-9)


def test_marker_bars_trace_the_corner_outside_the_footprint():
    size = (0.08, 0.13, 0.02)
    bars = marker_boxes(size)
    for (sx, sy, sz), (ox, oy, oz) in bars:
        assert sz == pytest.approx(0.001) and oz == pytest.approx(0.0005)
        assert {round(sx, 4), round(sy, 4)} == {0.055, 0.005}
        # a bar touches the footprint edge from outside: never overlaps the box's area
        assert (ox - sx / 2 >= size[0] / 2 - 1e-9) or (oy - sy / 2 >= size[1] / 2 - 1e-9)
        # and reaches the corner: its far end is 5 mm beyond the footprint on both axes
        assert ox + sx / 2 == pytest.approx(size[0] / 2 + 0.005)
        assert oy + sy / 2 == pytest.approx(size[1] / 2 + 0.005)


def test_scene_box_size_range_and_marker(scene):
    for seed in range(5):
        env = scene.reset(seed)
        bodies = env.world.bodies
        box = [b for b, i in bodies.items() if i.name == "box"][0]
        marker = [b for b, i in bodies.items() if i.name == "corner"][0]
        size = bodies[box].size
        assert 0.05 <= size[0] <= 0.15 and 0.05 <= size[1] <= 0.15 and 0.01 <= size[2] <= 0.06
        assert bodies[box].category == "rigid" and bodies[marker].category == "fixed"
        assert len(env.task.goals) == 1 and env.task.goals[0].matches.shape == (1, 4)


def test_reward_any_of_the_four_targets(scene):
    env = scene.reset(2)
    task = env.task
    box = task.goals[0].objects[0][0]
    targets = list(task.goals[0].targets)
    size = env.world.bodies[box].size
    assert task.reward(env) == 0.0
    for k, (pos, quat) in enumerate(targets):
        env.world.set_pose(box, (pos + [0.006, -0.004, size[2] / 2], quat))
        score = task.goal_score(env, task.goals[0])
        assert score == pytest.approx(1.0), f"target {k}"
        # 12 degrees off still counts, 20 degrees off does not (no symmetry)
        yaw = g.yaw_from_quat(quat)
        env.world.set_pose(box, (pos, g.quat_from_yaw(yaw + np.deg2rad(12))))
        assert task.goal_score(env, task.goals[0]) == pytest.approx(1.0)
        env.world.set_pose(box, (pos, g.quat_from_yaw(yaw + np.deg2rad(20))))
        assert task.goal_score(env, task.goals[0]) == 0.0
        env.world.set_pose(box, (pos + [0.012, 0.0, 0.0], quat))
        assert task.goal_score(env, task.goals[0]) == 0.0
    # a quarter turn about the marker's own centre does not align a corner (unless square)
    if abs(size[0] - size[1]) > 0.03:
        yaw = g.yaw_from_quat(targets[0][1])
        env.world.set_pose(box, (targets[0][0], g.quat_from_yaw(yaw + np.pi / 2)))
        assert task.goal_score(env, task.goals[0]) == 0.0
    env.world.set_pose(box, targets[3])
    assert task.reward(env) == pytest.approx(1.0) and task.done()


# ------------------------------------------------------------------------------ env


def test_same_seed_same_scene():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        env.reset(seed=3)
        a = scene_state(env)
        env.reset(seed=4)
        b = scene_state(env)
        env.reset(seed=3)
        c = scene_state(env)
    finally:
        env.close()
    np.testing.assert_array_equal(a[0], c[0])
    np.testing.assert_array_equal(a[1], c[1])
    assert not np.array_equal(a[1], b[1])  # a new box size



def test_oracle_few_seeds():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        for seed in (1, 3):
            total, steps, info = run_oracle(env, seed)
            assert total == pytest.approx(1.0, abs=1e-6) and info["is_success"], f"seed {seed}"
            assert steps <= AlignBoxCorner.max_steps
    finally:
        env.close()


@pytest.mark.slow
def test_oracle_several_seeds():
    failures = oracle_failures(TASK, range(30))
    assert not failures, failures
