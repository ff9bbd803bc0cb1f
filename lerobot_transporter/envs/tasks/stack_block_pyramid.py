"""stack-block-pyramid: stack six blocks into a 3-2-1 pyramid on a base (Ravens' ``ravens/tasks/stack_block_pyramid.py``).

Scene (randomness from ``env.rng``, in Ravens' order): a fixed base of three 5 x 5 x
0.5 cm squares at y = -0.05, 0, +0.05 in its frame, in three browns, sampled with footprint
0.05 x 0.15 x 0.005 (so its origin sits at z = 2.5 mm, the middle of the squares); then six
4 cm cubes (mass 0.01 kg, friction 1.0) coloured purple, blue, green, yellow, orange, red,
in that object order, each at a free pose.

Targets, in the base frame, orientation the base's: bottom row (0, -0.05, 0.03),
(0, 0, 0.03), (0, 0.05, 0.03); middle row (0, -0.025, 0.08), (0, 0.025, 0.08); top
(0, 0, 0.13). Three sequential pose goals, permutations within a row allowed, not between
rows: blocks 0-2 (purple, blue, green) to the bottom row, max_reward 1/2; blocks 3-4
(yellow, orange) to the middle row, 1/3; block 5 (red) to the top, 1/6. Symmetry pi/2
(a cube), pos_eps 1 cm, rot_eps 15 degrees; max_steps 12.

Deliberate choices: the target heights are Ravens' (a block resting on the base has its
centre 2.25 cm above the base origin, the row targets say 3 cm); z is never scored and
the place primitive descends until contact, so they only set where the descent starts.
The three browns of the base are Ravens' stand colours (light, normal and dark brown).
"""

from __future__ import annotations

import numpy as np

from ... import geometry as g
from .base import COLORS, Goal, Task

BASE_FOOTPRINT = (0.05, 0.15, 0.005)
#: The base's three squares: (size, offset) in the base frame.
BASE_SQUARES = [((0.05, 0.05, 0.005), (0.0, y, 0.0)) for y in (-0.05, 0.0, 0.05)]
#: Colours (RGBA) of the three squares: light, normal and dark brown.
BASE_RGBA = [
    (0.76, 0.60, 0.42, 1.0),
    (0.61, 0.46, 0.37, 1.0),
    (0.45, 0.33, 0.26, 1.0),
]
BLOCK_SIZE = (0.04, 0.04, 0.04)
BLOCK_MASS = 0.01
BLOCK_FRICTION = 1.0
BLOCK_COLORS = ("purple", "blue", "green", "yellow", "orange", "red")
#: Target positions in the base frame: bottom row (3), middle row (2), top (1).
PLACE_POSITIONS = [
    (0.0, -0.05, 0.03),
    (0.0, 0.0, 0.03),
    (0.0, 0.05, 0.03),
    (0.0, -0.025, 0.08),
    (0.0, 0.025, 0.08),
    (0.0, 0.0, 0.13),
]
#: (object indices, target indices, max_reward) of the three rows, bottom first.
ROWS = [((0, 1, 2), (0, 1, 2), 1 / 2), ((3, 4), (3, 4), 1 / 3), ((5,), (5,), 1 / 6)]
SYMMETRY = np.pi / 2


def add_base(env, pose) -> int:
    """The three-square base as one fixed body (one colour per square)."""
    import pybullet as p

    world = env.world
    body = world.add_boxes(BASE_SQUARES, pose, BASE_RGBA[1], category="fixed", name="base")
    # World.add_boxes colours every box alike; give each square its own brown.
    for k, rgba in enumerate(BASE_RGBA):
        p.changeVisualShape(body, -1, shapeIndex=k, rgbaColor=list(rgba), physicsClientId=world.client)
    return body


def pyramid_targets(base_pose) -> list[tuple[np.ndarray, np.ndarray]]:
    """World poses of the six slots (base orientation)."""
    quat = np.asarray(base_pose[1], dtype=np.float64)
    return [(g.transform_points(np.array(pos), base_pose), quat.copy()) for pos in PLACE_POSITIONS]


class StackBlockPyramid(Task):
    name = "stack-block-pyramid"
    max_steps = 12
    description = "stack the blocks into a pyramid: purple, blue and green at the bottom, yellow and orange in the middle, red on top"
    max_objects = 7

    def reset(self, env) -> None:
        super().reset(env)
        base_pose = self.require_random_pose(env, BASE_FOOTPRINT, "the base")
        add_base(env, base_pose)
        blocks = []
        for i, color in enumerate(BLOCK_COLORS):
            pose = self.require_random_pose(env, BLOCK_SIZE, f"block {i}")
            blocks.append(
                env.world.add_boxes(
                    [(BLOCK_SIZE, (0.0, 0.0, 0.0))], pose, (*COLORS[color], 1.0),
                    mass=BLOCK_MASS, friction=BLOCK_FRICTION, name=f"{color}_block",
                )  # fmt: skip
            )
        targets = pyramid_targets(base_pose)
        for objs, slots, reward in ROWS:
            self.goals.append(
                Goal(
                    objects=[(blocks[i], SYMMETRY) for i in objs],
                    matches=np.ones((len(objs), len(slots)), dtype=bool),
                    targets=[targets[j] for j in slots],
                    replace=False,
                    rotations=True,
                    metric="pose",
                    max_reward=reward,
                )
            )
