"""towers-of-hanoi: the move order and 1/7 rewards on constructed states, oracle, determinism."""

import numpy as np
import pytest

from lerobot_transporter import geometry as g
from lerobot_transporter.envs.tasks.towers_of_hanoi import TowersOfHanoi, hanoi_moves

from _helpers import FakeEnv, oracle_total

PEGS = [(np.array([0.5, y, 0.015]), g.quat_from_yaw(0.0)) for y in (-0.12, 0.0, 0.12)]
DISKS = [10, 11, 12]


def _setup():
    task, env = TowersOfHanoi(), FakeEnv()
    task.goals = task.make_goals(DISKS, PEGS)
    for d in DISKS:
        env.world.poses[d] = (PEGS[0][0].copy(), g.quat_from_yaw(0.0))
    return task, env


def _put(env, disk, peg, dx=0.0, yaw=0.0):
    env.world.poses[DISKS[disk]] = (PEGS[peg][0] + [dx, 0, 0], g.quat_from_yaw(yaw))


def test_recursive_solution():
    assert hanoi_moves(3) == [(0, 2), (1, 1), (0, 1), (2, 2), (0, 0), (1, 2), (0, 2)]
    assert len(hanoi_moves(4)) == 15


def test_each_correct_move_earns_one_seventh():
    task, env = _setup()
    total = 0.0
    for k, (disk, peg) in enumerate(hanoi_moves(3)):
        _put(env, disk, peg, yaw=0.7 * k)  # rotation never matters
        r = task.reward(env)
        assert r == pytest.approx(1 / 7)
        total += r
        assert task.done() == (k == 6)
    assert total == pytest.approx(1.0)
    assert task.total_reward == pytest.approx(1.0)


def test_out_of_order_moves_earn_nothing():
    task, env = _setup()
    _put(env, 1, 1)  # the second move made first
    assert task.reward(env) == 0.0
    _put(env, 2, 2)  # the largest disk straight to the goal peg
    assert task.reward(env) == 0.0
    _put(env, 0, 2)  # now the first move: only its own 1/7
    assert task.reward(env) == pytest.approx(1 / 7)
    # The second move's goal is already met by the earlier disk-1 move: it counts next step.
    assert task.reward(env) == pytest.approx(1 / 7)


def test_position_tolerance_one_centimetre():
    task, env = _setup()
    _put(env, 0, 2, dx=0.012)
    assert task.reward(env) == 0.0
    _put(env, 0, 2, dx=0.008)
    assert task.reward(env) == pytest.approx(1 / 7)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_oracle_solves(seed):
    assert oracle_total("towers-of-hanoi", seed) > 0.99


def test_same_seed_same_scene():
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401

    states = []
    for _ in range(2):
        env = gym.make("ravens/towers-of-hanoi-v1", heightmap_source="orthographic")
        obs, info = env.reset(seed=5)
        states.append((obs["heightmap"].copy(), info["object_poses"].copy()))
        env.close()
    np.testing.assert_array_equal(states[0][0], states[1][0])
    np.testing.assert_array_equal(states[0][1], states[1][1])
