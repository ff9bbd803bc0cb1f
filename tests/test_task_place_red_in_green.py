"""place-red-in-green: the generated bowl, the scene, the reward and the oracle."""

import gymnasium as gym
import numpy as np
import pytest

import lerobot_transporter.envs  # noqa: F401  (registers ravens/<task>)
from lerobot_transporter import geometry as g
from lerobot_transporter.envs.assets import bowl, meshes
from lerobot_transporter.envs.tasks.place_red_in_green import N_DISTRACTORS, PlaceRedInGreen

from _helpers import SceneEnv, oracle_failures, run_oracle, scene_state

TASK = "ravens/place-red-in-green-v1"


@pytest.fixture(scope="module")
def scene():
    env = SceneEnv(PlaceRedInGreen)
    yield env
    env.world.close()


def _bodies(env, prefix):
    return [b for b, info in env.world.bodies.items() if info.name.startswith(prefix)]


# ------------------------------------------------------------------------------ the bowl


def test_bowl_mesh_is_a_closed_centred_cup_of_the_right_size():
    verts, faces = bowl.bowl_mesh()
    assert meshes.is_watertight(faces)
    assert meshes.signed_volume(verts, faces) > 0  # outward normals
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    np.testing.assert_allclose(hi - lo, [0.115, 0.115, 0.035], atol=1e-9)
    np.testing.assert_allclose((hi[:2] + lo[:2]) / 2, [0, 0], atol=1e-9)  # centred
    assert lo[2] == 0.0
    # open: the inner floor (where blocks land) is wider than a 4 cm cube's diagonal
    assert 2 * bowl.FLOOR_RADIUS > 0.04 * np.sqrt(2)


def test_bowl_collision_parts_follow_the_mesh():
    """Every corner of every convex part lies inside the bowl's envelope, within 1.5 mm."""
    for part in bowl.bowl_collision_parts():
        if part["type"] == "cylinder":
            assert part["radius"] <= bowl.FOOT_RADIUS + 0.0015
            continue
        half = part["size"] / 2
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        pts = g.transform_points(corners, (part["position"], part["quaternion"]))
        r = np.hypot(pts[:, 0], pts[:, 1])
        assert pts[:, 2].min() > -0.0015 and pts[:, 2].max() < bowl.HEIGHT + 0.0015
        assert r.max() < bowl.RIM_RADIUS + 0.0015
        # the wall stays between the inner and outer cone surfaces at its corners' heights
        outer = bowl.FOOT_RADIUS + (bowl.RIM_RADIUS - bowl.FOOT_RADIUS) * pts[:, 2] / bowl.HEIGHT
        assert np.all(r < outer + 0.0015) and np.all(r > outer - bowl.WALL_THICKNESS - 0.0015)


def test_bowl_obj_is_cached_and_readable():
    path = bowl.bowl_obj_path()
    assert path.exists() and path.stat().st_size > 0
    assert bowl.bowl_obj_path() == path
    text = path.read_text()
    assert text.count("\nv ") == len(bowl.bowl_mesh()[0])


# ------------------------------------------------------------------------------ scene


def test_scene_counts_categories_and_colours(scene):
    for seed in range(3):
        env = scene.reset(seed)
        green = _bodies(env, "green_bowl_")
        red = _bodies(env, "red_block_")
        distractors = _bodies(env, "distractor_")
        assert 1 <= len(green) <= 3 and 1 <= len(red) <= len(green)
        assert len(distractors) == N_DISTRACTORS
        assert all(env.world.bodies[b].category == "fixed" for b in green)
        assert all(env.world.bodies[b].category == "rigid" for b in red + distractors)
        for b in _bodies(env, "distractor_bowl_"):
            assert env.world.bodies[b].category == "rigid"  # distractor bowls are movable
        goal = env.task.goals[0]
        assert [o for o, _ in goal.objects] == red and goal.matches.shape == (len(red), len(green))
        assert len(env.world.bodies) <= PlaceRedInGreen.max_objects


def test_blocks_dropped_into_a_bowl_stay_inside(scene):
    env = scene.reset(3)
    bowl_body = _bodies(env, "green_bowl_")[0]
    centre = env.world.get_pose(bowl_body)[0]
    for i, block in enumerate(_bodies(env, "red_block_")):
        env.world.set_pose(block, (centre + [0.0, 0.0, 0.06 + 0.05 * i], g.quat_from_yaw(0.4 * i)))
    env.world.settle()
    for block in _bodies(env, "red_block_"):
        pos = env.world.get_pose(block)[0]
        assert np.linalg.norm(pos[:2] - centre[:2]) < 0.05
        assert pos[2] < 0.08  # resting in (not on top of) the bowl, even when stacked
    assert env.world.get_pose(bowl_body)[0] == pytest.approx(centre)  # fixed


# ------------------------------------------------------------------------------ reward


def test_reward_counts_blocks_within_five_centimetres_of_a_green_bowl(scene):
    env = scene.reset(5)  # several bowls and blocks
    task = env.task
    goal = task.goals[0]
    blocks = [o for o, _ in goal.objects]
    targets = goal.targets
    assert len(blocks) >= 2, "pick a seed with at least two red blocks"
    assert task.reward(env) == 0.0
    # 4.5 cm from the bowl centre, any yaw (symmetry 0): counts
    env.world.set_pose(blocks[0], (targets[0][0] + [0.045, 0.0, 0.02], g.quat_from_yaw(1.0)))
    assert task.reward(env) == pytest.approx(1 / len(blocks))
    # 5.5 cm: does not
    env.world.set_pose(blocks[1], (targets[-1][0] + [0.0, 0.055, 0.02], g.quat_from_yaw(0.0)))
    assert task.reward(env) == pytest.approx(0.0)
    for k, block in enumerate(blocks):
        env.world.set_pose(block, (targets[k][0] + [0.0, 0.0, 0.02], g.quat_from_yaw(0.3 * k)))
    assert task.reward(env) == pytest.approx(1 - 1 / len(blocks))
    assert task.done() and task.total_reward == pytest.approx(1.0)


def test_two_blocks_in_one_bowl_both_count_as_in_ravens(scene):
    """Documented choice: Ravens' reward (any green bowl within 5 cm), not a matching."""
    env = scene.reset(5)
    task = env.task
    blocks = [o for o, _ in task.goals[0].objects]
    centre = task.goals[0].targets[0][0]
    for k, block in enumerate(blocks):
        dx = 0.04 * (k - (len(blocks) - 1) / 2)
        env.world.set_pose(block, (centre + [dx, 0.0, 0.02], g.quat_from_yaw(0.0)))
    assert task.reward(env) == pytest.approx(1.0)


def test_distractor_bowls_are_not_targets(scene):
    env = scene.reset(1)
    task = env.task
    others = _bodies(env, "distractor_bowl_")
    assert others, "pick a seed with a distractor bowl"
    block = [o for o, _ in task.goals[0].objects][0]
    env.world.set_pose(block, (env.world.get_pose(others[0])[0] + [0, 0, 0.02], g.quat_from_yaw(0)))
    assert task.reward(env) == 0.0


# ------------------------------------------------------------------------------ env


def test_same_seed_same_scene():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        env.reset(seed=7)
        a = scene_state(env)
        env.reset(seed=8)
        b = scene_state(env)
        env.reset(seed=7)
        c = scene_state(env)
    finally:
        env.close()
    np.testing.assert_array_equal(a[0], c[0])
    np.testing.assert_array_equal(a[1], c[1])
    assert a[0].shape != b[0].shape or not np.array_equal(a[0], b[0])


def test_oracle_one_seed():
    env = gym.make(TASK, heightmap_source="orthographic")
    try:
        total, steps, info = run_oracle(env, 1)
    finally:
        env.close()
    assert total == pytest.approx(1.0, abs=1e-6) and info["is_success"]
    assert steps <= PlaceRedInGreen.max_steps


@pytest.mark.slow
def test_oracle_several_seeds():
    failures = oracle_failures(TASK, range(20))
    assert not failures, failures
