"""stack-block-pyramid: the row goals and their rewards, the scene and the oracle."""

import gymnasium as gym
import numpy as np
import pytest

import lerobot_transporter.envs  # noqa: F401  (registers ravens/<task>)
from lerobot_transporter import geometry as g
from lerobot_transporter.envs.tasks.stack_block_pyramid import (
    BLOCK_COLORS,
    StackBlockPyramid,
    pyramid_targets,
)

from _helpers import SceneEnv, oracle_failures, scene_state

TASK = "ravens/stack-block-pyramid-v1"


@pytest.fixture(scope="module")
def scene():
    env = SceneEnv(StackBlockPyramid)
    yield env
    env.world.close()


def _blocks(env):
    by_name = {info.name: b for b, info in env.world.bodies.items()}
    return [by_name[f"{c}_block"] for c in BLOCK_COLORS]


def _base_pose(env):
    base = [b for b, info in env.world.bodies.items() if info.name == "base"][0]
    return env.world.get_pose(base)


def test_targets_in_the_base_frame():
    base = (np.array([0.5, 0.2, 0.0025]), g.quat_from_yaw(np.pi / 2))
    targets = pyramid_targets(base)
    # yaw pi/2 maps the base's +y onto world -x
    np.testing.assert_allclose(targets[0][0], [0.55, 0.2, 0.0325], atol=1e-12)
    np.testing.assert_allclose(targets[4][0], [0.475, 0.2, 0.0825], atol=1e-12)
    np.testing.assert_allclose(targets[5][0], [0.5, 0.2, 0.1325], atol=1e-12)
    assert all(np.allclose(q, base[1]) for _, q in targets)


def test_scene_goals(scene):
    env = scene.reset(0)
    task = env.task
    blocks = _blocks(env)
    assert [len(goal.objects) for goal in task.goals] == [3, 2, 1]
    assert [goal.max_reward for goal in task.goals] == pytest.approx([1 / 2, 1 / 3, 1 / 6])
    assert [o for goal in task.goals for o, _ in goal.objects] == blocks
    assert all(s == pytest.approx(np.pi / 2) for goal in task.goals for _, s in goal.objects)
    bodies = env.world.bodies
    assert sum(info.category == "fixed" for info in bodies.values()) == 1
    assert len(bodies) == StackBlockPyramid.max_objects


def _place(env, block, target, dyaw=0.0, offset=(0.0, 0.0)):
    pos, quat = target
    yaw = g.yaw_from_quat(quat) + dyaw
    env.world.set_pose(block, (pos + [offset[0], offset[1], 0.0], g.quat_from_yaw(yaw)))


def test_rows_in_order_with_permutations_and_symmetry(scene):
    env = scene.reset(1)
    task = env.task
    blocks = _blocks(env)
    targets = pyramid_targets(_base_pose(env))
    assert task.reward(env) == 0.0
    # the middle row first earns nothing: goals are consumed in order
    _place(env, blocks[3], targets[3])
    _place(env, blocks[4], targets[4])
    assert task.reward(env) == 0.0
    # bottom row in a permuted order, one turned a quarter (cube symmetry) and one 7 mm off
    _place(env, blocks[0], targets[2])
    _place(env, blocks[1], targets[0], dyaw=np.pi / 2 + np.deg2rad(10))
    assert task.reward(env) == pytest.approx(1 / 2 * 2 / 3)
    _place(env, blocks[2], targets[1], offset=(0.005, -0.005))
    assert task.reward(env) == pytest.approx(1 / 2 * 1 / 3)  # bottom complete: goal popped
    assert task.total_reward == pytest.approx(1 / 2) and len(task.goals) == 2
    # the middle row (already in place) counts on the next reward
    assert task.reward(env) == pytest.approx(1 / 3)
    # 20 degrees off the cube's symmetry does not count
    _place(env, blocks[5], targets[5], dyaw=np.deg2rad(20))
    assert task.reward(env) == 0.0 and not task.done()
    _place(env, blocks[5], targets[5], dyaw=-np.pi / 2)
    assert task.reward(env) == pytest.approx(1 / 6)
    assert task.done() and task.total_reward == pytest.approx(1.0)


def test_blocks_cannot_swap_rows(scene):
    env = scene.reset(2)
    task = env.task
    blocks = _blocks(env)
    targets = pyramid_targets(_base_pose(env))
    _place(env, blocks[5], targets[0])  # red (top) in the bottom row
    _place(env, blocks[3], targets[1])  # yellow (middle) in the bottom row
    _place(env, blocks[0], targets[2])
    assert task.reward(env) == pytest.approx(1 / 2 * 1 / 3)
    _place(env, blocks[1], targets[3])  # a bottom block in the middle row: nothing
    assert task.reward(env) == 0.0


def test_a_built_pyramid_stands(scene):
    """The six slots, stacked physically, hold under gravity and score 1."""
    env = scene.reset(3)
    task = env.task
    blocks = _blocks(env)
    targets = pyramid_targets(_base_pose(env))
    # resting heights: centres 2.25, 6.25, 10.25 cm above the base origin
    for block, (pos, quat), dz in zip(blocks, targets, [-0.0075] * 3 + [-0.0175] * 2 + [-0.0275]):
        env.world.set_pose(block, (pos + [0.0, 0.0, dz + 0.001], quat))
    env.world.settle()
    for _ in range(3):
        task.reward(env)
    assert task.total_reward == pytest.approx(1.0)


# ------------------------------------------------------------------------------ env


def test_same_seed_same_scene():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        env.reset(seed=5)
        a = scene_state(env)
        env.reset(seed=6)
        b = scene_state(env)
        env.reset(seed=5)
        c = scene_state(env)
    finally:
        env.close()
    np.testing.assert_array_equal(a[0], c[0])
    np.testing.assert_array_equal(a[1], c[1])
    assert not np.array_equal(a[0], b[0])



@pytest.mark.slow
def test_oracle_several_seeds():
    failures = oracle_failures(TASK, range(20))
    assert not failures, failures
