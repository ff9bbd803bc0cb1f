"""block-insertion and its 2DoF (translation) and 6DoF variants.

Scene: a red L-shaped block (legs 8 cm, width 3 cm, 4 cm tall, 0.1 kg, friction 0.3) and a
gray fixture of 2 mm walls tracing the L with about 9 mm clearance (1 cm to the wall
centre). Goal: the block's pose matches the fixture's (x, y within 1 cm, yaw within
15 degrees, no symmetry); one pick-and-place solves it (max_steps 3).

Both bodies have their origin at the inner corner of the L, as in Ravens; the L spans
[-0.015, 0.065] m in x and y. Deliberate choice: free-space sampling centres the 0.1 m
footprint on the L's bounding box (Ravens centres it on the origin, which lets the block
overhang its sampled footprint by up to 4 cm and occasionally overlap the fixture).

* ``block-insertion``: block and fixture at random positions and yaws.
* ``block-insertion-translation`` (2DoF): the block always starts at the same pose
  (0.5, 0, 0.02) m with yaw pi/2; the fixture varies in translation only (yaw pi/2).
* ``block-insertion-sixdof``: the fixture also floats at height U(0, 0.1) + 0.05 m with roll
  and pitch ~ U(-pi/4, pi/4); the oracle places in full SE(3); pos_eps 2 cm. The floating
  fixture has a 2 mm floor so a released block rests in it (Ravens' has only a 2 cm pad).
"""

from __future__ import annotations

import numpy as np

from ... import geometry as g
from .base import Goal, Task, rgba

#: L-block boxes: (size, offset) in the block frame, metres.
ELL_BOXES = [((0.08, 0.03, 0.04), (0.025, 0.0, 0.0)), ((0.03, 0.08, 0.0399), (0.0, 0.025, 0.0))]
#: Fixture walls: (size, offset) in the fixture frame, metres (4 cm tall, centred at z=0).
FIXTURE_WALLS = [
    ((0.1, 0.002, 0.04), (0.025, -0.025, 0.0)),
    ((0.05, 0.002, 0.04), (0.0, 0.075, 0.0)),
    ((0.05, 0.002, 0.04), (0.05, 0.025, 0.0)),
    ((0.002, 0.105, 0.04), (-0.025, 0.025, 0.0)),
    ((0.002, 0.055, 0.04), (0.025, 0.05, 0.0)),
    ((0.002, 0.055, 0.04), (0.075, 0.0, 0.0)),
]
#: Floor plates of the floating (6DoF) fixture, under the two legs of the L.
FIXTURE_FLOOR = [((0.1, 0.05, 0.002), (0.025, 0.0, -0.021)), ((0.05, 0.05, 0.002), (0.0, 0.05, -0.021))]
#: Offset of the L's bounding-box centre from its origin (inner corner), metres.
ELL_CENTRE = np.array([0.025, 0.025, 0.0])
FOOTPRINT = (0.1, 0.1, 0.04)
FIXTURE_RGBA = (0.73, 0.69, 0.67, 1.0)


class BlockInsertion(Task):
    name = "block-insertion"
    max_steps = 3
    description = "insert the red L-shaped block into the gray L-shaped fixture"
    max_objects = 2

    def _origin_from_centre(self, centre, quat):
        return centre - g.quat_rotate(quat, ELL_CENTRE)

    def sample_pose(self, env, yaw: float | None = None):
        centre, quat = self.require_random_pose(env, FOOTPRINT, "the block or fixture")
        if yaw is not None:
            quat = g.quat_from_yaw(yaw)
        return self._origin_from_centre(centre, quat), quat

    def block_pose(self, env):
        return self.sample_pose(env)

    def fixture_pose(self, env):
        return self.sample_pose(env)

    def add_fixture(self, env, pose) -> int:
        return env.world.add_boxes(FIXTURE_WALLS, pose, FIXTURE_RGBA, category="fixed", name="fixture")

    def reset(self, env) -> None:
        super().reset(env)
        block = env.world.add_boxes(
            ELL_BOXES, self.block_pose(env), rgba("red"), mass=0.1, friction=0.3, name="ell"
        )
        fixture_pose = self.fixture_pose(env)
        self.add_fixture(env, fixture_pose)
        self.goals.append(
            Goal(
                objects=[(block, 2 * np.pi)],
                matches=np.ones((1, 1), dtype=bool),
                targets=[fixture_pose],
                replace=False,
                rotations=True,
                metric="pose",
                max_reward=1.0,
            )
        )


class BlockInsertionTranslation(BlockInsertion):
    name = "block-insertion-translation"
    description = "insert the red L-shaped block into the gray L-shaped fixture (translation only)"
    BLOCK_START = (np.array([0.5, 0.0, 0.02]), g.quat_from_yaw(np.pi / 2))

    def block_pose(self, env):
        return self.BLOCK_START[0].copy(), self.BLOCK_START[1].copy()

    def fixture_pose(self, env):
        return self.sample_pose(env, yaw=np.pi / 2)


class BlockInsertionSixDof(BlockInsertion):
    name = "block-insertion-sixdof"
    description = "insert the red L-shaped block into the tilted gray L-shaped fixture"
    pos_eps = 0.02
    sixdof = True

    def fixture_pose(self, env):
        pos, quat = self.require_random_pose(env, FOOTPRINT, "the fixture")
        z = env.rng.uniform(0, 0.1) + 0.03 + 0.02
        roll, pitch = env.rng.uniform(-np.pi / 4, np.pi / 4, size=2)
        quat = g.quat_from_euler(roll, pitch, g.yaw_from_quat(quat))
        centre = np.array([pos[0], pos[1], z])
        return self._origin_from_centre(centre, quat), quat

    def add_fixture(self, env, pose) -> int:
        return env.world.add_boxes(
            FIXTURE_WALLS + FIXTURE_FLOOR, pose, FIXTURE_RGBA, category="fixed", name="fixture"
        )
