"""towers-of-hanoi: move three disks from the first peg to the third, one legal move a step.

Scene (Ravens' ``ravens/tasks/towers_of_hanoi.py``): a fixed stand of three 12 x 12 x 1 cm slabs at y = -0.12, 0, +0.12 m in
the stand frame (light, normal and dark brown), each with a peg (cylinder, radius 5 mm,
length 5 cm, centred 3 cm above the stand origin). The stand is sampled with the
footprint 0.12 x 0.36 x 0.01 m at a random yaw. Three annular disks, 1 cm thick, inner
radius 15 mm, outer radii 30 / 35 / 40 mm (disk 0 is the smallest; red, yellow, green;
mass 0.1 kg, friction 1.0), start stacked on peg 0 (largest at the bottom).

Goal: the 7-move recursive solution from peg 0 to peg 2 (spare peg 1). Each move is its
own goal worth 1/7: the moved disk's centre must be within 1 cm (x, y) of its target peg;
rotation is ignored (symmetry 0). Goals are consumed in order, so only the next correct
move earns reward. max_steps 14.

Deliberate choices:

* Assets are generated (``assets.kit_shapes.annulus_files``): the visual disk is a
  watertight 32-sided annulus mesh with its 15 mm hole. Physically, a disk is a solid
  cylinder of its outer radius and the pegs are **visual only** (the slabs collide). So
  disks stack flat and stably, and the suction cup never lands on a peg top. We tried
  real holes first (a compound of convex sectors, or a ring of boxes around pegs that
  collide): three stacked compound disks cost 2-14 ms per simulation step (hundreds of
  contact points between neighbouring pieces, within pybullet's contact threshold),
  versus ~0.1 ms for cylinders, and the oracle failed on seeds where a pressed disk
  tipped against a peg or the 2 cm cup hit a peg top (it stands 4 cm above the bottom
  disk). Consequence: a disk placed off its peg lies flat on the disk or slab below
  instead of hanging on the peg; it scores nothing either way (x, y beyond 1 cm).
  The stand is one fixed body: three box slabs (colliding) and three cylinder pegs
  (visual).
* Disks start resting on each other (0.5 mm apart) instead of dropped from Ravens'
  z = 0.02 / 0.035 / 0.05 m, so nothing bounces at reset.
* A target's z is the height of a disk lying on the stand (the lowest a disk can rest),
  so the place descent (which stops at contact) always has room; only x, y are scored.
* The oracle keeps the disk's current yaw when placing (the disks are rotationally
  symmetric, so turning them is pointless); Ravens turns each disk to the stand's yaw.
"""

from __future__ import annotations

import numpy as np

from ... import geometry as g
from ..assets import kit_shapes
from .base import COLORS, Goal, Task, rgba

#: Stand footprint (m) used for free-space sampling.
STAND_SIZE = (0.12, 0.36, 0.01)
SLAB_SIZE = (0.12, 0.12, 0.01)
#: Peg y offsets in the stand frame (m).
PEG_Y = (-0.12, 0.0, 0.12)
PEG_RADIUS = 0.005
PEG_LENGTH = 0.05
PEG_Z = 0.03
DISK_OUTER_RADII = (0.030, 0.035, 0.040)
DISK_INNER_RADIUS = 0.015
DISK_THICKNESS = 0.01
DISK_MASS = 0.1
DISK_FRICTION = 1.0
DISK_COLORS = ("red", "yellow", "green")
PEG_RGBA = (0.73, 0.69, 0.67, 1.0)


def hanoi_moves(n: int = 3, src: int = 0, dst: int = 2, spare: int = 1) -> list[tuple[int, int]]:
    """The recursive solution as (disk, target peg) pairs; disk 0 is the smallest."""
    if n == 0:
        return []
    return hanoi_moves(n - 1, src, spare, dst) + [(n - 1, dst)] + hanoi_moves(n - 1, spare, dst, src)


def _brown(scale: float) -> tuple[float, float, float, float]:
    return (*np.clip(np.array(COLORS["brown"]) * scale, 0, 1), 1.0)


class TowersOfHanoi(Task):
    name = "towers-of-hanoi"
    max_steps = 14
    description = "solve towers of hanoi: move the stack of disks from the first peg to the third"
    max_objects = 4

    # ------------------------------------------------------------ goals
    def make_goals(self, disks: list[int], peg_poses: list) -> list[Goal]:
        """One pose goal per move of the solution, each worth 1/7."""
        moves = hanoi_moves(len(disks))
        return [
            Goal(
                objects=[(disks[d], 0.0)],
                matches=np.ones((1, 1), dtype=bool),
                targets=[peg_poses[peg]],
                replace=False,
                rotations=True,
                metric="pose",
                max_reward=1.0 / len(moves),
            )
            for d, peg in moves
        ]

    # ------------------------------------------------------------ scene
    def _add_stand(self, env, pose) -> int:
        from ..world import Part

        slabs = [Part("box", size=tuple(SLAB_SIZE), position=(0.0, y, 0.0), rgba=rgb)
                 for y, rgb in zip(PEG_Y, (_brown(1.3), _brown(1.0), _brown(0.7)))]
        pegs = [Part("cylinder", radius=PEG_RADIUS, length=PEG_LENGTH, position=(0.0, y, PEG_Z), rgba=PEG_RGBA)
                for y in PEG_Y]
        # the slabs collide; the pegs are visual only
        return env.world.add_parts(pose, STAND_SIZE, visual=slabs + pegs, collision=slabs, mass=0,
                                   friction=None, category="fixed", name="stand")

    def _add_disk(self, env, visual_obj, radius, pose, color, size, name) -> int:
        from ..world import Part

        return env.world.add_parts(
            pose, size, visual=visual_obj, collision=Part("cylinder", radius=radius, length=DISK_THICKNESS),
            rgba=color, mass=DISK_MASS, friction=DISK_FRICTION, name=name,
        )

    def reset(self, env) -> None:
        super().reset(env)
        stand_pose = self.require_random_pose(env, STAND_SIZE, "the stand")
        self._add_stand(env, stand_pose)
        top = SLAB_SIZE[2] / 2  # slab top in the stand frame
        rest_z = top + DISK_THICKNESS / 2
        peg_poses = [
            g.pose_multiply(stand_pose, (np.array([0.0, y, rest_z]), np.array([0.0, 0.0, 0.0, 1.0])))
            for y in PEG_Y
        ]
        disks = []
        n = len(DISK_OUTER_RADII)
        for i, radius in enumerate(DISK_OUTER_RADII):
            vis, _, size = kit_shapes.annulus_files(radius, DISK_INNER_RADIUS, DISK_THICKNESS)
            level = n - 1 - i  # the largest disk lies at the bottom
            z = rest_z + level * (DISK_THICKNESS + 0.0005)
            pose = g.pose_multiply(stand_pose, (np.array([0.0, PEG_Y[0], z]), np.array([0.0, 0.0, 0.0, 1.0])))
            disks.append(self._add_disk(env, vis, radius, pose, rgba(DISK_COLORS[i]), size, f"disk{i}"))
        self.disks = disks
        self.peg_poses = peg_poses
        self.goals = self.make_goals(disks, peg_poses)

    # ------------------------------------------------------------ oracle
    def place_pose_for(self, env, body: int, pick_pose, target_pose):
        """Place at the target peg keeping the disk's current yaw (disks are symmetric)."""
        yaw = g.yaw_from_quat(env.world.get_pose(body)[1])
        return super().place_pose_for(env, body, pick_pose, (target_pose[0], g.quat_from_yaw(yaw)))
