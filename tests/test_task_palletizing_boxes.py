"""palletizing-boxes: stack layout, depalletizing order, zone reward, spawning, oracle."""

import time

import gymnasium as gym
import numpy as np
import pytest

import lerobot_transporter.envs  # noqa: F401  (registers ravens/<task>)
from lerobot_transporter import geometry as g
from lerobot_transporter.envs.tasks.base import Goal, object_points
from lerobot_transporter.envs.tasks.palletizing_boxes import (
    PALLET_POSITION,
    ZONE_SIZE,
    PalletizingBoxes,
    depalletizing_order,
    pallet_boxes,
    stack_layout,
)

from _helpers import FakeEnv, run_oracle

TASK = "ravens/palletizing-boxes-v1"
IDENT = np.array([0.0, 0.0, 0.0, 1.0])




def test_stack_is_18_boxes_in_transposed_layers_inside_the_zone():
    layout = stack_layout()
    assert len(layout) == 18
    sizes = np.array([s for s, _ in layout])
    pos = np.array([p for _, p in layout])
    np.testing.assert_allclose(sorted(sizes[0]), [0.0567, 0.0567, 0.09], atol=1e-4)
    for layer in range(3):
        s = sizes[6 * layer : 6 * layer + 6]
        assert np.allclose(s, s[0])
        assert len(np.unique(np.round(pos[6 * layer : 6 * layer + 6, 2], 6))) == 1
    # layers alternate: layer 0 and 2 long along y, layer 1 long along x
    assert sizes[0, 1] > sizes[0, 0] and sizes[6, 0] > sizes[6, 1] and sizes[12, 1] > sizes[12, 0]
    # each layer spans 0.19 x 0.19, centred on the pallet, inside the 0.30 x 0.25 zone
    for layer in range(3):
        lo = np.min(pos[6 * layer : 6 * layer + 6, :2] - sizes[6 * layer : 6 * layer + 6, :2] / 2, axis=0)
        hi = np.max(pos[6 * layer : 6 * layer + 6, :2] + sizes[6 * layer : 6 * layer + 6, :2] / 2, axis=0)
        np.testing.assert_allclose(hi - lo, [0.19, 0.19], atol=1e-9)
        np.testing.assert_allclose((hi + lo) / 2, PALLET_POSITION[:2], atol=1e-9)
    # layers rest on each other: the first on the pallet's top
    top = max(o[2] + s[2] / 2 for s, o in pallet_boxes()) + PALLET_POSITION[2]
    assert pos[0, 2] - sizes[0, 2] / 2 == pytest.approx(top)
    assert pos[6, 2] - sizes[6, 2] / 2 == pytest.approx(pos[0, 2] + sizes[0, 2] / 2)


def test_pallet_geometry_spans_its_nominal_size():
    boxes = pallet_boxes()
    lo = np.min([np.array(o) - np.array(s) / 2 for s, o in boxes], axis=0)
    hi = np.max([np.array(o) + np.array(s) / 2 for s, o in boxes], axis=0)
    np.testing.assert_allclose(hi - lo, [0.30, 0.25, 0.0375], atol=1e-9)
    assert lo[2] + PALLET_POSITION[2] == pytest.approx(0.0)  # stands on the table


def test_depalletizing_order_is_bottom_layer_first_and_random_within_layers():
    layout = stack_layout()
    orders = [depalletizing_order(layout, np.random.default_rng(s)) for s in range(6)]
    for order in orders:
        assert sorted(order) == list(range(18))
        layers = [i // 6 for i in order]
        assert layers == sorted(layers)  # bottom layer first: the reverse of depalletizing
    assert len({tuple(o) for o in orders}) > 1
    assert depalletizing_order(layout, np.random.default_rng(3)) == orders[3]


def _goal(layout):
    zone = ((PALLET_POSITION.copy(), IDENT.copy()), ZONE_SIZE[:2])
    ids = list(range(len(layout)))
    return Goal(
        objects=[(i, 0.0) for i in ids],
        matches=np.eye(len(ids), dtype=bool),
        targets=[(p, IDENT) for _, p in layout],
        replace=False,
        rotations=True,
        metric="zone",
        max_reward=1.0,
        zone=zone,
        points={i: object_points(s) for i, (s, _) in enumerate(layout)},
    )


def test_zone_reward_on_constructed_states():
    layout = stack_layout()
    task, env = PalletizingBoxes(), FakeEnv()
    task.goals = [_goal(layout)]
    for i, (_, p) in enumerate(layout):
        env.world.poses[i] = (np.array([p[0], p[1] - 10.0, 0.03]), IDENT)  # all parked
    assert task.reward(env) == 0.0
    for i in range(6):  # the bottom layer on the pallet: a third
        env.world.poses[i] = (layout[i][1], g.quat_from_yaw(np.pi))
    assert task.reward(env) == pytest.approx(1 / 3)
    for i in range(6, 18):  # rotated by a few degrees and shifted a little: still in the zone
        env.world.poses[i] = (layout[i][1] + [0.01, -0.01, 0.0], g.quat_from_yaw(0.05))
    # one box toppled off the pallet's +x side: its 45 points are outside
    env.world.poses[17] = (np.array([0.72, 0.25, 0.03]), IDENT)
    assert task.reward(env) == pytest.approx(2 / 3 - 1 / 18)
    assert not task.done()
    env.world.poses[17] = (layout[17][1], IDENT)
    assert task.reward(env) == pytest.approx(1 / 18)
    assert task.done() and task.total_reward == pytest.approx(1.0)


def test_same_seed_same_scene_and_spawning():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        _, a = env.reset(seed=5)
        _, b = env.reset(seed=5)
        np.testing.assert_array_equal(a["object_poses"], b["object_poses"])
        task = env.unwrapped.ravens_task
        # exactly one box is spawned, in the spawn half, resting on the table
        spawned = [bd for bd in task.boxes if -0.5 < env.unwrapped.world.get_pose(bd)[0][1] < 0]
        assert spawned == [task.boxes[0]] and len(task.to_spawn) == 17
        assert abs(env.unwrapped.world.get_pose(spawned[0])[0][2] - 0.0567 / 2) < 2e-3
        order_a = list(task.boxes)
        _, c = env.reset(seed=6)
        assert not np.array_equal(a["object_poses"], c["object_poses"]) or task.boxes != order_a
    finally:
        env.close()


@pytest.mark.slow
def test_oracle_stacks_all_boxes():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        for seed in (0, 1, 2):
            t = time.time()
            total, steps, info = run_oracle(env, seed)
            assert total == pytest.approx(1.0, abs=1e-6), f"seed {seed}: total {total} after {steps} steps"
            assert info["is_success"] and steps <= PalletizingBoxes.max_steps
            print(f"palletizing-boxes seed {seed}: {steps} steps, {time.time() - t:.1f} s")
    finally:
        env.close()


@pytest.mark.parametrize("episode_end", ["full", "ravens"])
def test_ravens_episode_end_is_the_first_action_after_the_last_spawn(episode_end):
    """Ravens ends palletizing at the first reward call after the 18th box spawned, stacked or
    not; the default episode runs on to success or the step limit."""
    env = gym.make(TASK, heightmap_source="orthographic", episode_end=episode_end)
    try:
        env.reset(seed=3)
        u, task = env.unwrapped, env.unwrapped.ravens_task
        targets = task.goals[0].targets
        for k in range(17):  # box k set on its stacked pose by hand: one action each, then the spawn
            u.world.set_pose(task.boxes[k], targets[k])
            task.after_step(u)
            task.reward(u)
            assert not task.done()
        assert not task.to_spawn  # the 18th box has spawned and waits in the spawn half
        assert task.total_reward == pytest.approx(17 / 18, abs=1e-6)
        refused = u.oracle_action()
        refused[7] = 3.0  # place x far outside the workspace: a no-op step, still an action
        _, reward, terminated, truncated, info = env.step(refused)
        assert reward == 0.0 and "place position" in info["action_error"]
        assert terminated == (episode_end == "ravens") and not truncated
        assert task.total_reward == pytest.approx(17 / 18, abs=1e-6)
    finally:
        env.close()


def test_episode_end_names_its_values():
    with pytest.raises(ValueError, match="episode_end: expected one of"):
        PalletizingBoxes(episode_end="early")
