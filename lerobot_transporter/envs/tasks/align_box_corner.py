"""align-box-corner: push a randomly sized box into the green L corner marker (Ravens' ``ravens/tasks/align_box_corner.py``).

The unseen-object case: every episode draws a new box size, x, y ~ U(0.05, 0.15) m and
z ~ U(0.01, 0.06) m (Ravens' ``get_random_size``), a box of mass 0.1 kg, friction 1.0,
coloured "random brown" (brown x U(0.5, 1.5), clipped to 1).

Corner marker (fixed, green, 1 mm tall, sampled with the box's footprint so its pose is
the box's target centre): two 5.5 cm x 5 mm bars tracing, just outside, the (+x, +y)
corner of a box footprint centred on the marker pose. Goal: the box pose matches any of
four targets (no symmetry, max_reward 1, max_steps 3), so any of the box's four corners may
go into the marker:

1. the marker pose;
2. the marker position with yaw + pi;
3. and 4. yaw + pi/2 and + 3 pi/2 with the centre moved by (sx/2 - sy/2, sy/2 - sx/2) in
   the marker frame (the box turned a quarter, its corner still on the marker's corner).

Deliberate choices:

* **Collision under the visual.** Ravens' marker template keeps its two 1 mm collision
  boxes at fixed offsets (0.025, 0) and (0, 0.025), i.e. inside the box's target
  footprint for most sizes, where a placed box rests on them tilted. Ours collides exactly
  where it is drawn (a choice of this project; docs/envs.md, "Simulator"): the bars lie outside the target footprint.
* Randomness in Ravens' order: box size, marker pose, box pose, box shade.
"""

from __future__ import annotations

import numpy as np

from ... import geometry as g
from .base import COLORS, Goal, Task

BOX_XY_RANGE = (0.05, 0.15)
BOX_Z_RANGE = (0.01, 0.06)
BOX_MASS = 0.1
BOX_FRICTION = 1.0
#: Marker bar length and width (m), height (m).
BAR_LENGTH = 0.055
BAR_WIDTH = 0.005
MARKER_HEIGHT = 0.001


def random_brown(rng) -> tuple[float, float, float, float]:
    """Ravens' ``color_random_brown``: the palette brown times U(0.5, 1.5), clipped."""
    shade = rng.random() + 0.5
    return (*np.clip(np.asarray(COLORS["brown"]) * shade, 0.0, 1.0).tolist(), 1.0)


def marker_boxes(box_size) -> list[tuple[tuple, tuple]]:
    """The corner marker's two bars as (size, offset) boxes in the marker frame.

    The bars meet just outside the (+x, +y) corner of a ``box_size`` footprint centred on
    the marker origin; the marker body is 1 mm tall, its bottom at the marker pose's z.
    """
    sx, sy = float(box_size[0]), float(box_size[1])
    z = MARKER_HEIGHT / 2
    return [
        ((BAR_LENGTH, BAR_WIDTH, MARKER_HEIGHT), (sx / 2 - 0.0225, sy / 2 + 0.0025, z)),
        ((BAR_WIDTH, BAR_LENGTH, MARKER_HEIGHT), (sx / 2 + 0.0025, sy / 2 - 0.0225, z)),
    ]


def corner_targets(marker_pose, box_size) -> list[tuple[np.ndarray, np.ndarray]]:
    """The four box poses that put one of the box's corners into the marker's corner."""
    pos, quat = np.asarray(marker_pose[0], dtype=np.float64), np.asarray(marker_pose[1], dtype=np.float64)
    yaw = g.yaw_from_quat(quat)
    flipped = (pos.copy(), g.quat_from_yaw(yaw + np.pi))
    sx, sy = float(box_size[0]), float(box_size[1])
    alt = np.array([sx / 2 - sy / 2, sy / 2 - sx / 2, 0.0])
    alt0 = g.pose_multiply((pos, quat), (alt, g.quat_from_yaw(np.pi / 2)))
    alt1 = g.pose_multiply((pos, quat), (alt, g.quat_from_yaw(3 * np.pi / 2)))
    return [(pos.copy(), quat.copy()), flipped, alt0, alt1]


class AlignBoxCorner(Task):
    name = "align-box-corner"
    max_steps = 3
    description = "align the brown box with the corner of the green L-shaped marker"
    max_objects = 2

    def reset(self, env) -> None:
        super().reset(env)
        rng = env.rng
        sx, sy = rng.uniform(*BOX_XY_RANGE, size=2)
        sz = rng.uniform(*BOX_Z_RANGE)
        box_size = np.array([sx, sy, sz])

        marker_pose = self.require_random_pose(env, (sx, sy, 0.0), "the corner marker")
        env.world.add_boxes(
            marker_boxes(box_size), marker_pose, (*COLORS["green"], 1.0), category="fixed", name="corner"
        )
        box_pose = self.require_random_pose(env, box_size, "the box")
        box = env.world.add_boxes(
            [(tuple(box_size), (0.0, 0.0, 0.0))], box_pose, random_brown(rng),
            mass=BOX_MASS, friction=BOX_FRICTION, name="box",
        )  # fmt: skip
        self.box_size = box_size
        self.goals.append(
            Goal(
                objects=[(box, 2 * np.pi)],
                matches=np.ones((1, 4), dtype=bool),
                targets=corner_targets(marker_pose, box_size),
                replace=False,
                rotations=True,
                metric="pose",
                max_reward=1.0,
            )
        )
