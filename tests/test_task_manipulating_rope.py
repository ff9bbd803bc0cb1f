"""manipulating-rope: targets, either-direction reward, the rope's build, the oracle."""

import time

import gymnasium as gym
import numpy as np
import pytest

import lerobot_transporter.envs  # noqa: F401  (registers ravens/<task>)
from lerobot_transporter import geometry as g
from lerobot_transporter.envs.tasks.base import Goal
from lerobot_transporter.envs.tasks.manipulating_rope import (
    BEAD_SPACING,
    N_BEADS,
    ROPE_LENGTH,
    ManipulatingRope,
    rope_matches,
    rope_targets,
    square_bars,
)

from _helpers import FakeEnv, run_oracle

TASK = "ravens/manipulating-rope-v1"
IDENT = np.array([0.0, 0.0, 0.0, 1.0])
SQUARE = (np.array([0.5, 0.1, 0.0]), g.quat_from_yaw(0.4))




def test_rope_constants_and_targets_along_the_open_side():
    assert ROPE_LENGTH == pytest.approx(0.2828, abs=1e-4) and BEAD_SPACING == pytest.approx(0.01414, abs=1e-5)
    targets = np.array(rope_targets(SQUARE))
    assert targets.shape == (N_BEADS, 3)
    local = g.transform_points(targets, g.pose_invert(SQUARE))
    np.testing.assert_allclose(local[:, 1], ROPE_LENGTH / 2, atol=1e-9)  # the open side, +y
    np.testing.assert_allclose(local[:, 2], 0.001, atol=1e-9)
    np.testing.assert_allclose(np.diff(local[:, 0]), -BEAD_SPACING, atol=1e-9)
    assert local[0, 0] == pytest.approx(ROPE_LENGTH / 2 - BEAD_SPACING / 2)
    # the three bars close the other sides: none lies on the open side
    for (sx, sy, sz), (_ox, oy, _oz) in square_bars():
        assert oy + sy / 2 <= ROPE_LENGTH / 2 + 1e-9 and sz == pytest.approx(0.001)
        assert not (sx > 0.2 and oy > 0)


def test_matches_are_identity_or_reversed():
    m = rope_matches()
    assert m.shape == (N_BEADS, N_BEADS) and m.sum() == 2 * N_BEADS
    assert all(m[i, i] and m[i, N_BEADS - 1 - i] for i in range(N_BEADS))


def _task_with_goal():
    task, env = ManipulatingRope(), FakeEnv()
    targets = [(t, IDENT) for t in rope_targets(SQUARE)]
    task.goals = [Goal([(i, 0.0) for i in range(N_BEADS)], rope_matches(), targets, False, False, "pose", 1.0)]
    return task, env, targets


@pytest.mark.parametrize("reverse", [False, True])
def test_reward_either_direction_within_two_centimetres(reverse):
    task, env, targets = _task_with_goal()
    order = list(range(N_BEADS))[::-1] if reverse else list(range(N_BEADS))
    for bead, j in enumerate(order):
        env.world.poses[bead] = (targets[j][0] + [0.012, -0.012, 0.004], g.quat_from_yaw(bead))
    assert task.reward(env) == pytest.approx(1.0)
    assert task.done()


def test_partial_credit_and_tolerance():
    task, env, targets = _task_with_goal()
    out = g.quat_rotate(SQUARE[1], [0.0, 0.025, 0.0])  # 2.5 cm off the side, outwards
    for bead in range(N_BEADS):
        env.world.poses[bead] = (targets[bead][0] + out, IDENT)
    assert task.reward(env) == 0.0
    for bead in range(5):
        env.world.poses[bead] = (targets[bead][0] + 0.019 / 0.025 * out, IDENT)
    assert task.reward(env) == pytest.approx(5 / N_BEADS)
    # a bead on another bead's (unmatched) target earns nothing
    env.world.poses[5] = (targets[7][0], IDENT)
    assert task.reward(env) == 0.0 and not task.done()


@pytest.mark.parametrize("reverse", [False, True])
def test_oracle_keeps_one_direction_of_the_rope(reverse):
    """The oracle may send bead i to target i or to n-1-i (the reward takes either), but
    it picks one direction per episode -- the nearer -- and keeps it after the rope moves."""
    task, env, targets = _task_with_goal()
    shift = g.quat_rotate(SQUARE[1], [0.0, 0.06, 0.0])  # 6 cm off the side: nothing matched
    order = list(range(N_BEADS))[::-1] if reverse else list(range(N_BEADS))
    for bead, j in enumerate(order):
        env.world.poses[bead] = (targets[j][0] + shift, IDENT)
    m = task.oracle_matches(env, task.goals[0])
    expect = np.eye(N_BEADS, dtype=bool)[::-1] if reverse else np.eye(N_BEADS, dtype=bool)
    np.testing.assert_array_equal(m, expect)
    # the rope is dragged the other way round: the direction does not flip, matched beads drop out
    for bead, j in enumerate(order[::-1]):
        env.world.poses[bead] = (targets[j][0] + shift, IDENT)
    env.world.poses[3] = (targets[order[3]][0], IDENT)
    m2 = task.oracle_matches(env, task.goals[0])
    expect[3, :] = False
    expect[:, order[3]] = False
    np.testing.assert_array_equal(m2, expect)


def test_task_attributes_follow_the_rope_primitive():
    assert ManipulatingRope.lift_height == 0.02 and ManipulatingRope.hold_speed == 0.001
    assert ManipulatingRope.pos_eps == 0.02 and ManipulatingRope.max_steps == 20
    assert ManipulatingRope.max_objects == N_BEADS + 1


def test_same_seed_same_scene_and_rope_is_connected():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        _, a = env.reset(seed=3)
        _, b = env.reset(seed=3)
        np.testing.assert_array_equal(a["object_poses"], b["object_poses"])
        _, c = env.reset(seed=4)
        assert not np.array_equal(a["object_poses"], c["object_poses"])
        beads = env.unwrapped.ravens_task.beads
        pos = np.array([env.unwrapped.world.get_pose(bd)[0] for bd in beads])
        gaps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        assert np.all(gaps < BEAD_SPACING + 0.004), gaps.max()  # the constraints hold
        assert np.all(pos[:, 2] < 0.03)  # the column has fallen and settled on the table
        assert a["object_mask"].sum() == N_BEADS + 1
    finally:
        env.close()


def test_oracle_connects_the_square_one_seed():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        total, steps, info = run_oracle(env, 0)
        assert total == pytest.approx(1.0, abs=1e-6) and info["is_success"], f"total {total} after {steps} steps"
    finally:
        env.close()


@pytest.mark.slow
def test_oracle_connects_the_square():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        for seed in (1, 2, 3, 4, 62):  # 62: the generic oracle's per-bead direction thrashed
            t = time.time()
            total, steps, info = run_oracle(env, seed)
            assert total == pytest.approx(1.0, abs=1e-6), f"seed {seed}: total {total} after {steps} steps"
            print(f"manipulating-rope seed {seed}: {steps} steps, {time.time() - t:.1f} s")
    finally:
        env.close()
