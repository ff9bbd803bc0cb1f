"""assembling-kits: put five shapes into the matching holes of a kit board.

Scene (Ravens' ``ravens/tasks/assembling_kits.py``): a fixed brown kit board 0.28 x 0.20 x 0.005 m at a random pose, with
five shallow dark holes at (-0.09, 0.045), (0, 0.045), (0.09, 0.045), (-0.045, -0.045),
(0.045, -0.045) m in the board frame, each at a random yaw. Five shapes are drawn **with
replacement** from the training shapes (ids 0-13, ``split`` ``train`` or ``val``) or the
held-out test shapes (ids 14-19, ``split`` ``test``); hole k has the outline of shape k,
and object k (colour purple, blue, green, yellow, red by slot) is that shape, about 6 cm
across and 2 cm tall, sampled with footprint 0.08 x 0.08 x 0.02 m at a random free pose.

Goal: one pose goal (max_reward 1, partial credit per object): an object counts when it
lies within 1 cm (x, y) and 15 degrees (yaw, modulo the shape's symmetry, see
``assets.kit_shapes.SYMMETRY``) of any hole with the same shape id. max_steps 10.

Deliberate choices:

* Shapes are generated (``assets.kit_shapes``): extruded outlines in the facts' footprints.
  Objects collide through a compound of convex pieces of their outline (letters, ring,
  star, flower and heart are concave; pybullet would convex-hull a single mesh).
* A hole is the shape's outline 2 mm tall on the board (as Ravens' 0.0001 z-scale), dark
  gray, fixed and **visual only** (no collision): a placed object rests flat on the board
  instead of teetering on a hole edge when it is a few millimetres off. It still shows in
  the colour and height maps.
* The oracle turns an object by the smallest rotation that matches the hole modulo the
  shape's symmetry (none at all for the circle and ring); Ravens always turns it to the
  hole's own yaw, which for symmetric shapes is an arbitrary choice among equals.
* The oracle's pick pixel is drawn uniformly over the object's mask as in Ravens, but
  redrawn (same generator, so still seeded) until at least 60% of the 2 cm suction
  cup's footprint lies on the object: on thin star points and letter strokes the cup
  otherwise touches the object's edge, tips it before the grasp, and the place misses
  (seen on train seed 7, the star).
* Meshes are centred on their (symmetry) centre, z in [-1, 1] cm, so a sampled pose at
  z = 0.01 m rests on the table.
"""

from __future__ import annotations

import numpy as np

from ... import geometry as g
from ...schema import PIXEL_SIZE
from ..assets import kit_shapes
from ..assets.kit_shapes import SYMMETRY, TEST_IDS, TRAIN_IDS
from .base import Goal, Task, rgba

KIT_SIZE = (0.28, 0.20, 0.005)
#: Hole centres (x, y) in the kit frame (m).
HOLE_XY = ((-0.09, 0.045), (0.0, 0.045), (0.09, 0.045), (-0.045, -0.045), (0.045, -0.045))
HOLE_RGBA = (0.2, 0.2, 0.2, 1.0)
OBJECT_FOOTPRINT = (0.08, 0.08, 0.02)
OBJECT_COLORS = ("purple", "blue", "green", "yellow", "red")
OBJECT_MASS = 0.1
OBJECT_FRICTION = 0.5
#: Suction cup radius (m), the share of its footprint that must lie on the picked object,
#: and the oracle's redraw budget.
CUP_RADIUS = 0.01
PICK_COVER = 0.6
PICK_TRIES = 20


def fold_yaw_towards(current_yaw: float, target_yaw: float, symmetry: float) -> float:
    """The yaw equivalent to ``target_yaw`` under ``symmetry`` nearest ``current_yaw``.

    Symmetry 0 (any rotation) returns ``current_yaw``.
    """
    if symmetry <= 0:
        return float(current_yaw)
    k = np.round((current_yaw - target_yaw) / symmetry)
    return float(target_yaw + k * symmetry)


class AssemblingKits(Task):
    name = "assembling-kits"
    max_steps = 10
    description = "put each shape into the hole of the same shape in the kit"
    max_objects = 11

    def shape_ids(self) -> tuple[int, ...]:
        """The shape ids this task's ``split`` draws from."""
        return TEST_IDS if self.split == "test" else TRAIN_IDS

    def make_goal(self, objects: list[int], shapes: list[int], hole_poses: list) -> Goal:
        shapes = np.asarray(shapes)
        return Goal(
            objects=[(b, SYMMETRY[int(s)]) for b, s in zip(objects, shapes)],
            matches=shapes[:, None] == shapes[None, :],
            targets=list(hole_poses),
            replace=False,
            rotations=True,
            metric="pose",
            max_reward=1.0,
        )

    def reset(self, env) -> None:
        super().reset(env)
        world = env.world
        kit_pose = self.require_random_pose(env, KIT_SIZE, "the kit")
        world.add_boxes([(KIT_SIZE, (0.0, 0.0, 0.0))], kit_pose, rgba("brown"), category="fixed", name="kit")
        shapes = [int(s) for s in env.rng.choice(self.shape_ids(), size=len(HOLE_XY), replace=True)]
        hole_z = KIT_SIZE[2] / 2 + kit_shapes.KIT_HOLE_HEIGHT / 2
        hole_poses = []
        for (x, y), shape in zip(HOLE_XY, shapes):
            yaw = float(env.rng.random() * 2 * np.pi)
            local = (np.array([x, y, hole_z]), g.quat_from_yaw(yaw))
            pose = g.pose_multiply(kit_pose, local)
            vis, _, size = kit_shapes.kit_shape_files(shape, kit_shapes.KIT_HOLE_HEIGHT)
            kit_shapes.add_mesh_body(world, vis, None, pose, HOLE_RGBA, size, category="fixed", name=f"hole{shape}")
            # The target: an object resting on the board at the hole (z is never scored).
            hole_poses.append((pose[0] + np.array([0.0, 0.0, kit_shapes.KIT_OBJECT_HEIGHT / 2]), pose[1]))
        objects = []
        for k, shape in enumerate(shapes):
            pose = self.require_random_pose(env, OBJECT_FOOTPRINT, f"object {k}")
            vis, col, size = kit_shapes.kit_shape_files(shape, kit_shapes.KIT_OBJECT_HEIGHT)
            objects.append(
                kit_shapes.add_mesh_body(
                    world, vis, col, pose, rgba(OBJECT_COLORS[k]), size,
                    mass=OBJECT_MASS, friction=OBJECT_FRICTION, name=kit_shapes.SHAPE_NAMES[shape],
                )
            )
        self.shapes = shapes
        self.objects = objects
        self.hole_poses = hole_poses
        self.goals.append(self.make_goal(objects, shapes, hole_poses))

    def oracle_poses(self, env):
        """The base oracle, its pick redrawn (up to ``PICK_TRIES``) until at least
        ``PICK_COVER`` of the suction cup's footprint lies on the object."""
        from ...geometry import xyz_to_pix
        from .base import TASK_BOUNDS

        poses = None
        scene = _RenderedOnce(env)  # nothing moves while the oracle redraws: one render, not two a try
        for _ in range(PICK_TRIES):
            poses = super().oracle_poses(scene)
            if poses is None:
                return None
            _, _, seg = scene.render_oracle()
            row, col = xyz_to_pix(poses[0].position, TASK_BOUNDS)
            body = int(seg[row, col])
            r = int(np.ceil(CUP_RADIUS / PIXEL_SIZE))
            rr, cc = np.mgrid[-r : r + 1, -r : r + 1]
            disc = rr**2 + cc**2 <= r * r
            rows = np.clip(row + rr[disc], 0, seg.shape[0] - 1)
            cols = np.clip(col + cc[disc], 0, seg.shape[1] - 1)
            if np.mean(seg[rows, cols] == body) >= PICK_COVER:
                return poses
        return poses

    def place_pose_for(self, env, body: int, pick_pose, target_pose):
        """Turn by the smallest rotation that matches the hole modulo the symmetry."""
        symmetry = 2 * np.pi
        for goal in self.goals[:1]:
            symmetry = dict(goal.objects).get(body, symmetry)
        yaw = g.yaw_from_quat(env.world.get_pose(body)[1])
        folded = fold_yaw_towards(yaw, g.yaw_from_quat(target_pose[1]), symmetry)
        return super().place_pose_for(env, body, pick_pose, (target_pose[0], g.quat_from_yaw(folded)))


class _RenderedOnce:
    """``env`` whose ``render_oracle()`` answers from one render made on creation (everything
    else is ``env``'s): for oracle code that looks at a scene it does not change."""

    def __init__(self, env):
        self._env = env
        self._maps = env.render_oracle()

    def render_oracle(self):
        return self._maps

    def __getattr__(self, name):
        return getattr(self._env, name)


__all__ = ["AssemblingKits", "fold_yaw_towards"]
