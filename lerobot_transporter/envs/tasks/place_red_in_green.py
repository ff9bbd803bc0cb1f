"""place-red-in-green: put every red block into a green bowl (Ravens' ``ravens/tasks/place_red_in_green.py``).

Scene, in Ravens' order (all randomness from ``env.rng``):

* ``n_bowls`` ~ U{1, 2, 3} fixed green bowls, each sampled with footprint 0.12 x 0.12 x 0;
* ``n_blocks`` ~ U{1, ..., n_bowls} red 4 cm cubes (mass 0.01 kg, friction 1.0);
* exactly 10 distractors, each a block (p = 0.5) or a bowl; distractor colours cycle
  through the palette without red (blocks) or without green (bowls), indexed by the
  distractor count as in Ravens; distractor bowls are **rigid** (movable, 0.1 kg).

Goal: one pose goal, every red block to any free green bowl (match matrix all ones,
replace False, symmetry 0 so only x, y count), ``pos_eps`` 5 cm, max_reward 1; max_steps 10.

Deliberate choices:

* **The bowl is generated and centred.** Ravens' ``cup.obj`` has its bounding-box centre
  about 2.6 cm from the body origin, so its target pose is off the visual centre and the
  5 cm tolerance absorbs the offset. Our bowl (``assets/bowl.py``: a shallow cone-walled
  cup, 11.5 cm across and 3.5 cm tall, origin at the centre of its bottom) is centred on
  its origin and we keep the 5 cm tolerance: a block counts when its centre is within 5 cm
  of the bowl's centre, i.e. anywhere on the bowl's floor or lower walls (the inner floor
  is 6.9 cm across, the rim 10.7 cm inside), and the oracle drops blocks in the middle.
* **Collision is a compound of convex parts** (floor cylinder + 24 tilted wall boxes,
  consistent with the visual mesh to about 1 mm), the same for fixed and rigid bowls;
  built here with pybullet directly because ``World`` has no compound-of-primitives
  body yet.
* **The reward is Ravens'.** As in Ravens, a block counts when *any* green bowl is within
  5 cm, so two blocks sharing one bowl both count (replace=False only steers the oracle
  to free bowls). Kept for comparability with the paper's numbers.
* **Bounded retries.** Ravens retries a distractor forever until a free pose exists. Here
  a draw that finds no free space is retried (a new block/bowl coin flip) at most
  ``DISTRACTOR_TRIES`` times in all, so a full table gives fewer than 10 distractors
  instead of hanging; target bowls and red blocks must fit (else ``RuntimeError``).
"""

from __future__ import annotations

import numpy as np

from ..assets import bowl as bowl_asset
from .base import COLORS, Goal, Task

#: Footprint used to sample bowl and block poses (m), as Ravens.
BOWL_FOOTPRINT = (0.12, 0.12, 0.0)
BLOCK_SIZE = (0.04, 0.04, 0.04)
BLOCK_MASS = 0.01
BLOCK_FRICTION = 1.0
#: Mass (kg) and friction of a movable distractor bowl.
BOWL_MASS = 0.1
BOWL_FRICTION = 0.5
N_DISTRACTORS = 10
#: Most free-pose draws spent on distractors in one episode.
DISTRACTOR_TRIES = 100
#: Distractor colours, palette order without red (blocks) / green (bowls).
BLOCK_COLORS = [name for name in COLORS if name != "red"]
BOWL_COLORS = [name for name in COLORS if name != "green"]


def add_bowl(env, pose, rgba, fixed: bool, name: str = "bowl") -> int:
    """Add a generated bowl body: visual mesh + compound convex collision.

    Registers the body with ``env.world`` (size = the bowl's bounding box; category
    ``fixed`` or ``rigid``) like ``World.add_mesh`` does.
    """
    from ..world import Part

    parts = [
        Part(q["type"] if q["type"] == "cylinder" else "box", size=tuple(q.get("size", (0.0, 0.0, 0.0))),
             radius=float(q.get("radius", 0.0)), length=float(q.get("length", 0.0)),
             position=tuple(q["position"]), quaternion=tuple(q["quaternion"]))
        for q in bowl_asset.bowl_collision_parts()
    ]
    return env.world.add_parts(
        pose, bowl_asset.SIZE, visual=bowl_asset.bowl_obj_path(), collision=parts, rgba=rgba,
        mass=0.0 if fixed else BOWL_MASS, friction=BOWL_FRICTION, category="fixed" if fixed else "rigid", name=name,
    )


class PlaceRedInGreen(Task):
    name = "place-red-in-green"
    max_steps = 10
    pos_eps = 0.05
    description = "put the red blocks in the green bowls"
    #: 3 bowls + 3 red blocks + 10 distractors.
    max_objects = 16

    def add_block(self, env, pose, color: str, name: str) -> int:
        return env.world.add_boxes(
            [(BLOCK_SIZE, (0.0, 0.0, 0.0))], pose, (*COLORS[color], 1.0),
            mass=BLOCK_MASS, friction=BLOCK_FRICTION, name=name,
        )  # fmt: skip

    def reset(self, env) -> None:
        super().reset(env)
        rng = env.rng
        n_bowls = int(rng.integers(1, 4))
        n_blocks = int(rng.integers(1, n_bowls + 1))

        bowl_poses = []
        for i in range(n_bowls):
            pose = self.require_random_pose(env, BOWL_FOOTPRINT, "a green bowl")
            add_bowl(env, pose, (*COLORS["green"], 1.0), fixed=True, name=f"green_bowl_{i}")
            bowl_poses.append(pose)
        blocks = []
        for i in range(n_blocks):
            pose = self.require_random_pose(env, BLOCK_SIZE, "a red block")
            blocks.append(self.add_block(env, pose, "red", f"red_block_{i}"))

        n_distractors = tries = 0
        while n_distractors < N_DISTRACTORS and tries < DISTRACTOR_TRIES:
            tries += 1
            is_block = bool(rng.random() > 0.5)
            size = BLOCK_SIZE if is_block else BOWL_FOOTPRINT
            pose = self.get_random_pose(env, size)
            if pose[0] is None:
                continue
            if is_block:
                color = BLOCK_COLORS[n_distractors % len(BLOCK_COLORS)]
                self.add_block(env, pose, color, f"distractor_block_{n_distractors}")
            else:
                color = BOWL_COLORS[n_distractors % len(BOWL_COLORS)]
                add_bowl(env, pose, (*COLORS[color], 1.0), fixed=False, name=f"distractor_bowl_{n_distractors}")
            n_distractors += 1

        self.goals.append(
            Goal(
                objects=[(b, 0.0) for b in blocks],
                matches=np.ones((n_blocks, n_bowls), dtype=bool),
                targets=bowl_poses,
                replace=False,
                rotations=True,
                metric="pose",
                max_reward=1.0,
            )
        )
