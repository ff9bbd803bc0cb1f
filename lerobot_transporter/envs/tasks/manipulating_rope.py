"""manipulating-rope: lay a 20-bead rope along the open side of a three-sided square.

Scene (Ravens' ``ravens/tasks/manipulating_rope.py``): a rope of ``N_BEADS`` = 20 beads, each a 1 cm collision cube (half
extent 5 mm) with a 7.5 mm-radius sphere visual and 0.1 kg; consecutive beads are joined by
point-to-point constraints (max force 100 N) at ``BEAD_SPACING`` = L / 20 = 1.414 cm, where
L = 2 x 0.005 x 20 x sqrt(2) = 0.283 m is the rope length. Beads 1-18 are red, the two end
beads white. A green, visual-only three-sided square of side L (1 cm bars, 1 mm tall,
open at +y of its frame) is placed with ``get_random_pose`` over an L x L footprint; the rope
starts as a vertical chain above a free point (``get_random_pose`` with a 0.1 m footprint,
first bead 0.05 m + one spacing above the table) and falls into a random heap while the
env settles the reset.

Goal: the pose metric with ``pos_eps`` = 2 cm and rotation ignored (symmetry 0): 20 targets
evenly along the open side, from corner (L/2, L/2) to (-L/2, L/2) of the square frame at
bead-interval centres, z = 1 mm; the match matrix is identity OR anti-identity, so the
rope may lie either way round. Reward = fraction of beads within 2 cm of a matched target.
The oracle is the generic one (farthest bead from its nearest open target first,
``rotations`` False; its direction fixed per episode, see ``oracle_matches``), with Ravens' rope primitive: lift only ``lift_height`` = 2 cm and move
at ``hold_speed`` = 0.001 rad per step while holding.

Deliberate choices: Ravens steps a fixed 480 simulation steps after building the rope;
here the env's settle rule (every body slower than 5 mm/s, step-capped) settles it, so the
reset costs only as many steps as the heap needs. The bead body's reported size is its
visible bounding box (the 1.5 cm sphere), as Ravens reports visual dimensions.

The world has no sphere visuals or constraints yet, so the beads are built here with
pybullet directly (imported lazily) and registered in ``env.world.bodies``.
"""

from __future__ import annotations

import numpy as np

from ... import geometry as g
from .base import Goal, Task, rgba

N_BEADS = 20
BEAD_HALF_EXTENT = 0.005
BEAD_VISUAL_RADIUS = 0.0075
BEAD_MASS = 0.1
#: Rope length L (m): 2 * 0.005 * 20 * sqrt(2).
ROPE_LENGTH = 2 * BEAD_HALF_EXTENT * N_BEADS * np.sqrt(2)
BEAD_SPACING = ROPE_LENGTH / N_BEADS
CONSTRAINT_FORCE = 100.0
SQUARE_BAR_WIDTH = 0.01
SQUARE_HEIGHT = 0.001
END_BEAD_RGBA = (1.0, 1.0, 1.0, 1.0)


def square_bars(length: float = ROPE_LENGTH):
    """(size, offset) of the square's three visual bars in its frame; open side at +y."""
    half = length / 2 - SQUARE_BAR_WIDTH / 2
    z = SQUARE_HEIGHT / 2
    return [
        ((length, SQUARE_BAR_WIDTH, SQUARE_HEIGHT), (0.0, -half, z)),
        ((SQUARE_BAR_WIDTH, length, SQUARE_HEIGHT), (half, 0.0, z)),
        ((SQUARE_BAR_WIDTH, length, SQUARE_HEIGHT), (-half, 0.0, z)),
    ]


def rope_targets(square_pose, length: float = ROPE_LENGTH, n: int = N_BEADS):
    """The ``n`` target points (world) along the open side, at bead-interval centres."""
    corner0 = g.transform_points(np.array([length / 2, length / 2, 0.001]), square_pose)
    corner1 = g.transform_points(np.array([-length / 2, length / 2, 0.001]), square_pose)
    inc = (corner1 - corner0) / n
    return [corner0 + (i + 0.5) * inc for i in range(n)]


def rope_matches(n: int = N_BEADS) -> np.ndarray:
    """Identity OR anti-identity: bead i may go to target i or target n - 1 - i."""
    return (np.eye(n) + np.eye(n)[::-1]) > 0


def add_rope(world, start_xy, start_z: float, n: int = N_BEADS) -> list[int]:
    """Build the bead chain as a vertical column above ``start_xy``; returns bead ids.

    Bead i sits at z = start_z + (i + 1) * spacing; each bead's origin is pinned to the
    point one spacing above its parent's origin by a point-to-point constraint.
    """
    import pybullet as p

    from ..world import Part

    c = world.client
    collision = Part("box", size=(2 * BEAD_HALF_EXTENT,) * 3)
    beads = []
    parent = -1
    pos = np.array([start_xy[0], start_xy[1], start_z], dtype=np.float64)
    for i in range(n):
        pos[2] += BEAD_SPACING
        colour = rgba("red") if 0 < i < n - 1 else END_BEAD_RGBA
        bead = world.add_parts(
            (pos.copy(), (0.0, 0.0, 0.0, 1.0)), np.full(3, 2 * BEAD_VISUAL_RADIUS),
            visual=Part("sphere", radius=BEAD_VISUAL_RADIUS), collision=collision, rgba=colour,
            mass=BEAD_MASS, friction=None, name=f"bead{i}",
        )
        if parent >= 0:
            cid = p.createConstraint(
                parentBodyUniqueId=parent,
                parentLinkIndex=-1,
                childBodyUniqueId=bead,
                childLinkIndex=-1,
                jointType=p.JOINT_POINT2POINT,
                jointAxis=(0, 0, 0),
                parentFramePosition=(0, 0, BEAD_SPACING),
                childFramePosition=(0, 0, 0),
                physicsClientId=c,
            )
            p.changeConstraint(cid, maxForce=CONSTRAINT_FORCE, physicsClientId=c)
        beads.append(bead)
        parent = bead
    return beads


class ManipulatingRope(Task):
    name = "manipulating-rope"
    max_steps = 20
    pos_eps = 0.02
    lift_height = 0.02
    hold_speed = 0.001
    description = "manipulate the rope to connect the open ends of the square"
    max_objects = N_BEADS + 1  # beads + the square
    #: The oracle's rope direction this episode: 0 bead i -> target i, 1 -> target n-1-i.
    oracle_direction: int | None = None

    def reset(self, env) -> None:
        super().reset(env)
        self.oracle_direction: int | None = None
        world = env.world
        square_pose = self.require_random_pose(env, (ROPE_LENGTH, ROPE_LENGTH, 0.0), "the square")
        self.square_pose = square_pose
        self.square = world.add_boxes(
            square_bars(),
            square_pose,
            rgba("green"),
            category="fixed",
            name="square",
            size=(ROPE_LENGTH, ROPE_LENGTH, SQUARE_HEIGHT),
            collision=False,
        )
        start, _ = self.require_random_pose(env, (0.1, 0.1, 0.1), "the rope")
        self.beads = add_rope(world, start[:2], start[2])
        ident = np.array([0.0, 0.0, 0.0, 1.0])
        self.goals.append(
            Goal(
                objects=[(b, 0.0) for b in self.beads],
                matches=rope_matches(),
                targets=[(t, ident.copy()) for t in rope_targets(square_pose)],
                replace=False,
                rotations=False,
                metric="pose",
                max_reward=1.0,
            )
        )

    def oracle_matches(self, env, goal: Goal) -> np.ndarray:
        """The generic oracle's open matches, restricted to one direction of the rope.

        The reward accepts bead i on target i or on target n-1-i; the generic oracle lets
        each bead take its nearer end independently, and on some seeds it then pulls the
        rope towards one end and back (seed 62: 39 steps, total 0.25 at the 20-step limit).
        The oracle therefore fixes the direction once per episode, at its first action, as
        the permutation with the smaller summed bead-to-target distance, and keeps it."""
        matches = self._open_matches(env, goal)
        n = len(goal.objects)
        if self.oracle_direction is None:
            xyz = np.array([env.world.get_pose(b)[0] for b, _ in goal.objects])
            tgt = np.array([t[0] for t in goal.targets])
            forward = float(np.linalg.norm(xyz - tgt, axis=1).sum())
            backward = float(np.linalg.norm(xyz - tgt[::-1], axis=1).sum())
            self.oracle_direction = 0 if forward <= backward else 1
        keep = np.eye(n, dtype=bool) if self.oracle_direction == 0 else np.eye(n, dtype=bool)[::-1]
        return matches & keep


__all__ = ["ManipulatingRope", "rope_targets", "rope_matches", "square_bars", "add_rope"]
