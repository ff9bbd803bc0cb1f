"""The paper's reward metrics on constructed states (no simulator)."""

import numpy as np
import pytest

from lerobot_transporter import geometry as g
from lerobot_transporter.envs.tasks.base import Goal, Task, object_points
from lerobot_transporter.envs.tasks.block_insertion import BlockInsertion, BlockInsertionSixDof

from _helpers import FakeEnv


def _pose_goal(task, env, symmetry, target):
    env.world.poses[1] = target
    task.goals = [Goal([(1, symmetry)], np.ones((1, 1), bool), [target], False, True, "pose", 1.0)]


TARGET = (np.array([0.5, 0.0, 0.02]), g.quat_from_yaw(0.3))


@pytest.mark.parametrize(
    "dx, dyaw_deg, expected",
    [(0.005, 0, 1.0), (0.015, 0, 0.0), (0.0, 10, 1.0), (0.0, 20, 0.0), (0.007, -14, 1.0), (0.0, 355, 1.0)],
)
def test_pose_metric_translation_and_rotation_tolerance(dx, dyaw_deg, expected):
    task, env = BlockInsertion(), FakeEnv()
    _pose_goal(task, env, 2 * np.pi, TARGET)
    env.world.poses[1] = (TARGET[0] + [dx, 0, 0], g.quat_from_yaw(0.3 + np.deg2rad(dyaw_deg)))
    assert task.reward(env) == pytest.approx(expected)
    assert task.done() == (expected == 1.0)


def test_pose_metric_ignores_z():
    task, env = BlockInsertion(), FakeEnv()
    _pose_goal(task, env, 2 * np.pi, TARGET)
    env.world.poses[1] = (TARGET[0] + [0, 0, 0.1], TARGET[1])
    assert task.reward(env) == 1.0


def test_symmetric_objects_fold_yaw():
    task, env = Task(), FakeEnv()
    _pose_goal(task, env, np.pi / 2, TARGET)  # a square: 90 degrees maps onto itself
    env.world.poses[1] = (TARGET[0], g.quat_from_yaw(0.3 + np.pi / 2 + np.deg2rad(5)))
    assert task.reward(env) == 1.0
    task2, env2 = Task(), FakeEnv()
    _pose_goal(task2, env2, 2 * np.pi, TARGET)  # no symmetry: the same 95 degrees fails
    env2.world.poses[1] = (TARGET[0], g.quat_from_yaw(0.3 + np.pi / 2 + np.deg2rad(5)))
    assert task2.reward(env2) == 0.0
    task3, env3 = Task(), FakeEnv()
    _pose_goal(task3, env3, 0.0, TARGET)  # symmetry 0: rotation ignored
    env3.world.poses[1] = (TARGET[0], g.quat_from_yaw(2.0))
    assert task3.reward(env3) == 1.0


def test_sixdof_uses_two_centimetres():
    task, env = BlockInsertionSixDof(), FakeEnv()
    _pose_goal(task, env, 2 * np.pi, TARGET)
    env.world.poses[1] = (TARGET[0] + [0.015, 0, 0], TARGET[1])
    assert task.reward(env) == 1.0


def test_partial_credit_and_delta_rewards():
    task, env = Task(), FakeEnv()
    targets = [(np.array([0.4 + 0.1 * i, 0, 0.02]), g.quat_from_yaw(0)) for i in range(3)]
    far = (np.array([0.3, 0.3, 0.02]), g.quat_from_yaw(0))
    for i in range(3):
        env.world.poses[i] = far
    task.goals = [Goal([(i, 0.0) for i in range(3)], np.eye(3, dtype=bool), targets, False, True, "pose", 1.0)]
    assert task.reward(env) == 0.0
    env.world.poses[0] = targets[0]
    assert task.reward(env) == pytest.approx(1 / 3)
    env.world.poses[1] = targets[1]
    assert task.reward(env) == pytest.approx(1 / 3)  # a delta, not the running total
    assert task.total_reward == pytest.approx(2 / 3) and not task.done()
    env.world.poses[2] = targets[2]
    assert task.reward(env) == pytest.approx(1 / 3)
    assert task.done() and task.total_reward == pytest.approx(1.0)
    assert task.reward(env) == 0.0  # no goals left: the total stays at 1


def test_object_points_two_centimetre_grid():
    assert len(object_points([0.01, 0.01, 0.01])) == 1
    assert len(object_points([0.09, 0.057, 0.057])) == 5 * 3 * 3


def test_zone_metric_counts_fraction_of_points():
    task, env = Task(), FakeEnv()
    zone = ((np.array([0.5, 0.0, 0.0]), g.quat_from_yaw(0.0)), (0.12, 0.12))
    size = np.array([0.08, 0.02, 0.02])  # 4 points along x at -0.04, -0.02, 0, 0.02
    pts = object_points(size)
    assert len(pts) == 4
    env.world.poses[7] = (np.array([0.5, 0.0, 0.01]), g.quat_from_yaw(0.0))
    task.goals = [Goal([(7, 0.0)], np.ones((1, 1), bool), [zone[0]], True, False, "zone", 1.0, zone=zone, points={7: pts})]
    assert task.goal_score(env, task.goals[0]) == pytest.approx(1.0)
    env.world.poses[7] = (np.array([0.5 + 0.09, 0.0, 0.01]), g.quat_from_yaw(0.0))  # points at 0.05..0.11
    assert task.goal_score(env, task.goals[0]) == pytest.approx(0.25)
    env.world.poses[7] = (np.array([0.5, 0.0, 0.5]), g.quat_from_yaw(0.0))  # above z 0.30
    assert task.goal_score(env, task.goals[0]) == 0.0
