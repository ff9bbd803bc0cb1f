"""sweeping-piles: the zone outline, the zone reward, the push oracle's geometry, the oracle."""

import time

import gymnasium as gym
import numpy as np
import pytest

import lerobot_transporter.envs  # noqa: F401  (registers ravens/<task>)
from lerobot_transporter import geometry as g
from lerobot_transporter.envs.tasks.base import Goal, object_points
from lerobot_transporter.envs.tasks.sweeping_piles import (
    EDGE_DEPTH,
    N_BLOCKS,
    PUSH_STOP_SHORT,
    QUEUE_OFFSET,
    SweepingPiles,
    zone_bars,
)

from _helpers import FakeEnv

TASK = "ravens/sweeping-piles-v1"
ZONE = (np.array([0.5, -0.25, 0.0]), g.quat_from_yaw(0.3))




def _task(n=N_BLOCKS):
    task, env = SweepingPiles(), FakeEnv()
    pts = object_points((0.01, 0.01, 0.01))
    task.blocks = list(range(n))
    task.goals = [
        Goal([(i, 0.0) for i in range(n)], np.ones((n, 1), bool), [ZONE], True, False, "zone", 1.0,
             zone=(ZONE, (0.12, 0.12)), points={i: pts for i in range(n)})
    ]
    return task, env


def _in_zone(local_xy, yaw=0.0):
    return (g.transform_points(np.array([local_xy[0], local_xy[1], 0.005]), ZONE), g.quat_from_yaw(0.3 + yaw))


def test_zone_outline_is_12_cm_outer_10_8_inner():
    bars = zone_bars()
    lo = np.min([np.array(o) - np.array(s) / 2 for s, o in bars], axis=0)
    hi = np.max([np.array(o) + np.array(s) / 2 for s, o in bars], axis=0)
    np.testing.assert_allclose(hi - lo, [0.12, 0.12, 0.001], atol=1e-9)
    assert lo[2] == pytest.approx(0.0)
    for (sx, sy, _), (ox, oy, _) in bars:  # each bar 6 mm wide, its inner face at 5.4 cm
        assert min(sx, sy) == pytest.approx(0.006)
        assert max(abs(ox), abs(oy)) - min(sx, sy) / 2 == pytest.approx(0.054)


def test_zone_reward_counts_each_block_point():
    task, env = _task()
    for i in range(N_BLOCKS):
        env.world.poses[i] = _in_zone((0.2, 0.0))
    assert task.reward(env) == 0.0
    for i in range(25):
        env.world.poses[i] = _in_zone((0.01 * (i % 5) - 0.02, 0.01 * (i // 5) - 0.02), yaw=i)
    assert task.reward(env) == pytest.approx(0.5)
    # the single sample point sits at the cube's (-5, -5) mm corner
    env.world.poses[25] = _in_zone((0.058, 0.0))  # point at 0.053: inside
    env.world.poses[26] = _in_zone((-0.058, 0.0))  # point at -0.063: outside
    assert task.reward(env) == pytest.approx(1 / N_BLOCKS)
    assert task.outside_blocks(env) == [26] + list(range(27, N_BLOCKS))
    for i in range(26, N_BLOCKS):
        env.world.poses[i] = _in_zone((0.0, 0.0))
    task.reward(env)
    assert task.done() and task.total_reward == pytest.approx(1.0)


def test_edge_push_moves_a_block_straight_in_just_far_enough():
    task, env = _task(1)
    env.world.poses[0] = _in_zone((0.075, 0.01))
    start = env.world.poses[0][0][:2]
    end = task.edge_push_end(env, 0, ZONE, start)
    local = g.transform_points(np.array([end[0], end[1], 0.0]), g.pose_invert(ZONE))
    # along the zone's -x normal, y unchanged
    assert local[1] == pytest.approx(0.01)
    # the blade front stops QUEUE_OFFSET behind where the block's centre should end
    assert local[0] + PUSH_STOP_SHORT - QUEUE_OFFSET == pytest.approx(EDGE_DEPTH)
    env.world.poses[0] = _in_zone((0.2, 0.0))  # far away: the centre-directed push
    assert task.edge_push_end(env, 0, ZONE, env.world.poses[0][0][:2]) is None


def test_blade_stop_backs_off_with_a_longer_queue():
    task, env = _task(30)
    for i in range(30):
        env.world.poses[i] = _in_zone((0.3, 0.0))  # out of the corridor
    start = g.transform_points(np.array([0.2, 0.0, 0.0]), ZONE)[:2]
    centre = ZONE[0][:2]
    v = (centre - start) / np.linalg.norm(centre - start)
    empty = task.blade_stop(env, start, v, centre)
    for i in range(30):
        env.world.poses[i] = _in_zone((0.15 - 0.004 * i, 0.0))  # a queue on the push line
    full = task.blade_stop(env, start, v, centre)
    assert -PUSH_STOP_SHORT <= full < empty <= 0.02


def test_task_uses_the_spatula_and_push():
    assert SweepingPiles.end_effector == "spatula" and SweepingPiles.primitive == "push"
    assert SweepingPiles.max_objects == N_BLOCKS + 1 and SweepingPiles.max_steps == 20


def test_same_seed_same_scene():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        _, a = env.reset(seed=7)
        _, b = env.reset(seed=7)
        np.testing.assert_array_equal(a["object_poses"], b["object_poses"])
        _, c = env.reset(seed=8)
        assert not np.array_equal(a["object_poses"], c["object_poses"])
        assert a["object_mask"].sum() == N_BLOCKS + 1
        blocks = a["object_poses"][a["object_sizes"][:, 0] < 0.02]
        assert len(blocks) == N_BLOCKS and np.all(blocks[:, 2] < 0.02)
    finally:
        env.close()


@pytest.mark.slow
def test_oracle_sweeps_the_pile():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        for seed in (0, 1, 2):
            t = time.time()
            obs, info = env.reset(seed=seed)
            total, steps, done = 0.0, 0, False
            while not done:
                action = env.unwrapped.oracle_action()
                assert action is not None
                obs, reward, terminated, truncated, info = env.step(action)
                total += reward
                steps += 1
                done = terminated or truncated
            assert total == pytest.approx(1.0, abs=1e-6), f"seed {seed}: total {total} after {steps} pushes"
            print(f"sweeping-piles seed {seed}: {steps} pushes, {time.time() - t:.1f} s")
    finally:
        env.close()
