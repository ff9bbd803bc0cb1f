"""assembling-kits: symmetry rules on constructed states, shape splits, meshes, oracle."""

import math

import numpy as np
import pytest

from lerobot_transporter import geometry as g
from lerobot_transporter.envs.assets import kit_shapes as ks, meshes
from lerobot_transporter.envs.tasks.assembling_kits import AssemblingKits, fold_yaw_towards

from _helpers import FakeEnv, oracle_total

HOLES = [(np.array([0.4 + 0.09 * k, 0.1, 0.012]), g.quat_from_yaw(0.3 * k)) for k in range(5)]


def _score(shapes, placements):
    """placements: per object (hole index, extra yaw deg, dx m); returns the first reward."""
    task, env = AssemblingKits(), FakeEnv()
    objects = list(range(5))
    task.goals = [task.make_goal(objects, shapes, HOLES)]
    for body, (hole, dyaw, dx) in zip(objects, placements):
        pos, quat = HOLES[hole]
        env.world.poses[body] = (pos + [dx, 0, 0], g.quat_from_yaw(g.yaw_from_quat(quat) + math.radians(dyaw)))
    return task.reward(env)


NAME = {n: i for i, n in enumerate(ks.SHAPE_NAMES)}


@pytest.mark.parametrize(
    "shape, dyaw, expected",
    [
        ("square", 90, 1), ("square", 45, 0), ("plus", 270, 1), ("triangle", 120, 1), ("triangle", 60, 0),
        ("pentagon", 72, 1), ("star", 144, 1), ("star", 36, 0), ("hexagon", 60, 1), ("hexagon", 30, 0),
        ("diamond", 180, 1), ("diamond", 90, 0), ("rectangle", 180, 1), ("flower", 90, 1),
        ("circle", 37, 1), ("ring", 123, 1), ("letter_R", 180, 0), ("letter_R", 10, 1),
        ("letter_A", 90, 0), ("heart", 180, 0), ("letter_M", 360, 1), ("letter_E", -14, 1),
    ],
)  # fmt: skip
def test_symmetry_of_each_shape(shape, dyaw, expected):
    shapes = [NAME[shape]] + [NAME["square"]] * 4
    placements = [(0, dyaw, 0.0)] + [(k, 0, 0.3) for k in range(1, 5)]  # only object 0 in place
    assert _score(shapes, placements) == pytest.approx(0.2 * expected)


def test_same_shapes_may_swap_holes_other_shapes_may_not():
    shapes = [NAME["letter_T"], NAME["letter_T"], NAME["circle"], NAME["square"], NAME["star"]]
    swapped = [(1, 0, 0.0), (0, 0, 0.0), (2, 0, 0.0), (3, 0, 0.0), (4, 0, 0.0)]
    assert _score(shapes, swapped) == pytest.approx(1.0)
    wrong = [(0, 0, 0.0), (1, 0, 0.0), (3, 0, 0.0), (2, 0, 0.0), (4, 0, 0.0)]  # circle <-> square
    assert _score(shapes, wrong) == pytest.approx(0.6)
    off = [(0, 0, 0.011), (1, 0, 0.009), (2, 0, 0.0), (3, 0, 0.0), (4, 0, 0.0)]
    assert _score(shapes, off) == pytest.approx(0.8)


def test_fold_yaw_towards():
    assert fold_yaw_towards(1.0, 0.1, 0.0) == 1.0
    assert fold_yaw_towards(1.5, 0.0, math.pi / 2) == pytest.approx(math.pi / 2)
    assert fold_yaw_towards(3.0, 0.0, 2 * math.pi) == pytest.approx(0.0)
    assert fold_yaw_towards(-2.0, 0.5, math.pi) == pytest.approx(0.5 - math.pi)


def test_splits_draw_from_disjoint_shape_sets():
    train, val, test = AssemblingKits("train"), AssemblingKits("val"), AssemblingKits("test")
    assert set(train.shape_ids()) == set(range(14)) == set(val.shape_ids())
    assert set(test.shape_ids()) == set(range(14, 20))
    assert not set(train.shape_ids()) & set(test.shape_ids())
    assert [ks.SHAPE_NAMES[i] for i in test.shape_ids()] == [
        "letter_E", "letter_L", "ring", "hexagon", "heart", "letter_M"
    ]  # fmt: skip


@pytest.mark.parametrize("shape_id", range(20))
def test_meshes_watertight_and_convex_pieces_cover_the_shape(shape_id):
    outline, holes = ks.shape_outline(shape_id)
    verts, faces = ks.solid_mesh(outline, holes, ks.KIT_OBJECT_HEIGHT)
    assert meshes.is_watertight(faces)
    area = abs(meshes.polygon_area(outline)) - sum(abs(meshes.polygon_area(h)) for h in holes)
    assert meshes.signed_volume(verts, faces) == pytest.approx(area * ks.KIT_OBJECT_HEIGHT, rel=1e-6)
    parts = ks.convex_parts(outline, holes)
    assert sum(abs(meshes.polygon_area(q)) for q in parts) == pytest.approx(area, rel=1e-9)
    for q in parts:
        assert meshes.polygon_area(q) > 0
        d = np.roll(q, -1, axis=0) - q
        cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
        assert (cross > -1e-12).all()  # convex, counter-clockwise
    for _v, f in ks.part_meshes(outline, holes, ks.KIT_OBJECT_HEIGHT):
        assert meshes.is_watertight(f)
    size = outline.max(axis=0) - outline.min(axis=0)
    assert 0.03 < size.max() <= 0.0751  # about 6 cm across (25 units at most)


def test_written_obj_files(tmp_path):
    vis, col = ks._files("t", *ks.shape_outline(NAME["ring"]), 0.02, tmp_path)
    text = col.read_text()
    assert text.count("\no part") == len(ks.convex_parts(*ks.shape_outline(NAME["ring"])))
    assert vis.read_text().startswith("# generated")


@pytest.mark.slow
@pytest.mark.parametrize("seed, split", [(0, "train"), (1, "train"), (2, "test"), (3, "test")])
def test_oracle_solves(seed, split):
    assert oracle_total("assembling-kits", seed, split) > 0.99


def test_same_seed_same_scene_and_test_split_uses_test_shapes():
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401

    states = []
    for _ in range(2):
        env = gym.make("ravens/assembling-kits-v1", heightmap_source="orthographic", split="test")
        obs, info = env.reset(seed=7)
        assert set(env.unwrapped.ravens_task.shapes) <= set(range(14, 20))
        states.append((obs["heightmap"].copy(), info["object_poses"].copy()))
        env.close()
    np.testing.assert_array_equal(states[0][0], states[1][0])
    np.testing.assert_array_equal(states[0][1], states[1][1])


def test_oracle_renders_the_scene_once_per_decision(monkeypatch):
    """The pick is redrawn until the suction cup covers the object; the scene does not move
    meanwhile, so one top-down render serves every try (it was two renders a try)."""
    import gymnasium as gym

    from lerobot_transporter.envs import gym_env, gym_id

    env = gym.make(gym_id("assembling-kits"), heightmap_source="orthographic")
    try:
        env.reset(seed=0)
        calls = []
        real = gym_env.RavensEnv.render_oracle
        monkeypatch.setattr(gym_env.RavensEnv, "render_oracle", lambda self: calls.append(1) or real(self))
        assert env.unwrapped.oracle_action() is not None
        assert len(calls) == 1
    finally:
        env.close()
