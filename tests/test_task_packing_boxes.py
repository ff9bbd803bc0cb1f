"""packing-boxes: the KD split, the zone metric on constructed states, oracle, determinism."""

import numpy as np
import pytest

from lerobot_transporter import geometry as g
from lerobot_transporter.envs.tasks.packing_boxes import MARGIN, MIN_OBJECT_DIM, PackingBoxes, kd_split

from _helpers import FakeEnv, oracle_total


@pytest.mark.parametrize("seed", range(20))
def test_kd_split_partitions_the_container(seed):
    rng = np.random.default_rng(seed)
    sx, sy = rng.uniform(0.05, 0.3, size=2)
    lo, hi = np.array([MARGIN, MARGIN, 0.0]), np.array([sx - MARGIN, sy - MARGIN, 0.05])
    leaves = kd_split(rng, lo, hi)
    sizes = np.array([high - low for low, high in leaves])
    assert (sizes[:, 2] == 0.05).all()
    assert (sizes[:, :2] <= 2 * MIN_OBJECT_DIM + 1e-12).all()
    if len(leaves) > 1:  # every cut leaves at least 5 cm minus half the gap on each side
        assert (sizes[:, :2] >= min(MIN_OBJECT_DIM - MARGIN / 2, *(hi - lo)[:2]) - 1e-12).all()
    for (l1, h1) in leaves:
        assert (l1 >= lo - 1e-12).all() and (h1 <= hi + 1e-12).all()
    for i, (l1, h1) in enumerate(leaves):  # pairwise disjoint, 1 cm apart along a split axis
        for l2, h2 in leaves[i + 1:]:
            gap = np.maximum(l2 - h1, l1 - h2)[:2]
            assert gap.max() >= MARGIN - 1e-9
    assert len(leaves) <= PackingBoxes.max_steps


def _goal():
    task, env = PackingBoxes(), FakeEnv()
    zone_pose = (np.array([0.5, 0.0, 0.025]), g.quat_from_yaw(0.4))
    sizes = [np.array([0.06, 0.08, 0.05]), np.array([0.05, 0.05, 0.05])]
    local = [np.array([-0.04, 0.0, 0.002]), np.array([0.04, 0.0, 0.002])]
    targets = [g.pose_multiply(zone_pose, (p, np.array([0, 0, 0, 1.0]))) for p in local]
    task.goals = [task.make_goal([1, 2], sizes, targets, zone_pose, (0.2, 0.12, 0.05))]
    return task, env, zone_pose, targets


def test_zone_metric_counts_grid_points_inside():
    task, env, zone_pose, targets = _goal()
    # Box 1 (3 x 4 x 3 = 36 points) packed, box 2 (3 x 3 x 3 = 27 points) far away.
    env.world.poses[1] = targets[0]
    env.world.poses[2] = (np.array([0.3, 0.4, 0.025]), g.quat_from_yaw(1.0))
    assert task.reward(env) == pytest.approx(36 / 63)
    assert not task.done()
    # Any yaw inside the zone is fine for the zone metric; both in: done.
    env.world.poses[2] = (targets[1][0], g.quat_from_yaw(2.0))
    assert task.reward(env) == pytest.approx(27 / 63)
    assert task.done()


def test_zone_metric_uses_the_zone_frame():
    task, env, zone_pose, targets = _goal()
    env.world.poses[1] = targets[0]
    env.world.poses[2] = targets[1]
    # Shifted 8 cm along the zone's x axis: box 2 now sticks out past the +x wall.
    shift = g.quat_rotate(zone_pose[1], [0.08, 0, 0])
    env.world.poses[2] = (targets[1][0] + shift, targets[1][1])
    # Its grid columns sit at zone x = 0.095, 0.115, 0.135: only the first is inside |x| < 0.1.
    assert task.goal_score(env, task.goals[0]) == pytest.approx((36 + 9) / 63)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_oracle_solves(seed):
    assert oracle_total("packing-boxes", seed) > 0.99


def test_oracle_solves_fast_seed():
    assert oracle_total("packing-boxes", 2) > 0.99  # two boxes: about 10 s


def test_same_seed_same_scene():
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401

    states = []
    for _ in range(2):
        env = gym.make("ravens/packing-boxes-v1", heightmap_source="orthographic")
        obs, info = env.reset(seed=11)
        states.append((obs["heightmap"].copy(), info["object_poses"].copy(), info["object_mask"].sum()))
        env.close()
    np.testing.assert_array_equal(states[0][0], states[1][0])
    np.testing.assert_array_equal(states[0][1], states[1][1])
    assert states[0][2] >= 2
