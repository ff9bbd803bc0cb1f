"""packing-boxes: pack boxes that were cut from a container's volume back into it.

Scene (Ravens' ``ravens/tasks/packing_boxes.py``): a fixed brown container with inner size x, y ~ U(0.05, 0.3) m and
height 0.05 m (2 mm floor and walls) at a random pose. Its inner volume, less a 1 cm
margin in x and y, is cut by a random KD split: while any side is longer than 2 x 5 cm,
an axis among the splittable ones is chosen uniformly and cut at a uniform position
leaving at least 5 cm on each side, with a 1 cm gap between the halves. Every leaf
becomes a box (colour drawn from the palette without brown), which is then moved to a
random free pose; its packed pose is its target. At most 19 boxes occur in practice
(20 000 sampled scenes), under max_steps 20.

Goal: zone metric over the container's inner footprint (points of each box's 2 cm grid
inside |x| < sx/2, |y| < sy/2 of the container frame, z < 0.30), max_reward 1. The
oracle packs the box farthest from its target first (R/HEAD; the older code went
largest first).

Deliberate choices:

* Targets sit on the container floor (Ravens' are 2.5 cm higher, a harmless quirk since
  z is never scored and the place descent stops at contact).
* The oracle turns a box by the smallest rotation that matches its target modulo pi (a
  box maps onto itself under a half turn); Ravens always turns it to the container yaw.
* When a box finds no free pose (rare), the whole scene is drawn again from the same
  generator (so it stays a pure function of the seed) instead of failing.
* Boxes carry symmetry 0 in the goal, as in Ravens: the oracle counts a box within
  1 cm of its target as packed and never picks it again.
"""

from __future__ import annotations

import numpy as np

from ... import geometry as g
from .assembling_kits import fold_yaw_towards
from .base import COLORS, Goal, Task, object_points, rgba

CONTAINER_RANGE = (0.05, 0.3)
CONTAINER_HEIGHT = 0.05
WALL = 0.002
MARGIN = 0.01
MIN_OBJECT_DIM = 0.05
BOX_MASS = 0.1
BOX_COLORS = tuple(c for c in COLORS if c != "brown")
MAX_SCENE_TRIES = 10


def kd_split(rng, lo, hi, margin: float = MARGIN, min_dim: float = MIN_OBJECT_DIM) -> list[tuple[np.ndarray, np.ndarray]]:
    """Ravens' KD split of the box [lo, hi] (m): the list of leaf boxes (lo, hi)."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    size = hi - lo
    splittable = np.flatnonzero(size > 2 * min_dim)
    if splittable.size == 0:
        return [(lo, hi)]
    axis = int(rng.choice(splittable))
    cut = rng.random() * (size[axis] - 2 * min_dim) + lo[axis] + min_dim
    hi1, lo2 = hi.copy(), lo.copy()
    hi1[axis] = cut - margin / 2
    lo2[axis] = cut + margin / 2
    return kd_split(rng, lo, hi1, margin, min_dim) + kd_split(rng, lo2, hi, margin, min_dim)


def container_boxes(inner_size) -> list[tuple[tuple, tuple]]:
    """(size, offset) boxes of a container (floor and four walls), origin at its centre."""
    sx, sy, sz = inner_size
    ox, oy = sx + 2 * WALL, sy + 2 * WALL
    return [
        ((ox, oy, WALL), (0.0, 0.0, -sz / 2 + WALL / 2)),
        ((WALL, oy, sz), ((sx + WALL) / 2, 0.0, 0.0)),
        ((WALL, oy, sz), (-(sx + WALL) / 2, 0.0, 0.0)),
        ((sx, WALL, sz), (0.0, (sy + WALL) / 2, 0.0)),
        ((sx, WALL, sz), (0.0, -(sy + WALL) / 2, 0.0)),
    ]


class PackingBoxes(Task):
    name = "packing-boxes"
    max_steps = 20
    description = "pack all the boxes inside the brown container"
    #: Container plus at most 25 boxes (5 per axis is the most the split can make).
    max_objects = 26

    def make_goal(self, boxes: list[int], sizes: list, targets: list, zone_pose, zone_size) -> Goal:
        return Goal(
            objects=[(b, 0.0) for b in boxes],
            matches=np.eye(len(boxes), dtype=bool),
            targets=list(targets),
            replace=False,
            rotations=True,
            metric="zone",
            max_reward=1.0,
            zone=(zone_pose, (float(zone_size[0]), float(zone_size[1]))),
            points={b: object_points(s) for b, s in zip(boxes, sizes)},
        )

    def _build(self, env):
        world = env.world
        sx, sy = env.rng.uniform(*CONTAINER_RANGE, size=2)
        inner = np.array([sx, sy, CONTAINER_HEIGHT])
        footprint = inner + np.array([2 * WALL, 2 * WALL, 0.0])
        zone_pose = self.get_random_pose(env, footprint)
        if zone_pose[0] is None:
            return None
        container = world.add_boxes(
            container_boxes(inner), zone_pose, rgba("brown"), category="fixed", name="container",
            size=footprint,
        )
        leaves = kd_split(env.rng, [MARGIN, MARGIN, 0.0], [sx - MARGIN, sy - MARGIN, CONTAINER_HEIGHT])
        floor_z = -CONTAINER_HEIGHT / 2 + WALL
        boxes, sizes, targets = [], [], []
        for lo, hi in leaves:
            size = hi - lo
            local = np.array([(lo[0] + hi[0]) / 2 - sx / 2, (lo[1] + hi[1]) / 2 - sy / 2, floor_z + size[2] / 2])
            target = g.pose_multiply(zone_pose, (local, np.array([0.0, 0.0, 0.0, 1.0])))
            color = BOX_COLORS[int(env.rng.integers(len(BOX_COLORS)))]
            boxes.append(world.add_boxes([(tuple(size), (0.0, 0.0, 0.0))], target, rgba(color), mass=BOX_MASS, name="box"))
            sizes.append(size)
            targets.append(target)
        for box, size in zip(boxes, sizes):
            pose = self.get_random_pose(env, size)
            if pose[0] is None:
                for b in [container, *boxes]:
                    world.remove(b)
                return None
            world.set_pose(box, pose)
        return boxes, sizes, targets, zone_pose, inner

    def reset(self, env) -> None:
        super().reset(env)
        for _ in range(MAX_SCENE_TRIES):
            built = self._build(env)
            if built is not None:
                break
        else:
            raise RuntimeError(f"{self.name}: no scene fits after {MAX_SCENE_TRIES} tries")
        boxes, sizes, targets, zone_pose, inner = built
        self.boxes = boxes
        self.goals.append(self.make_goal(boxes, sizes, targets, zone_pose, inner))

    def place_pose_for(self, env, body: int, pick_pose, target_pose):
        """Turn by the smallest rotation that matches the target modulo a half turn."""
        yaw = g.yaw_from_quat(env.world.get_pose(body)[1])
        folded = fold_yaw_towards(yaw, g.yaw_from_quat(target_pose[1]), np.pi)
        return super().place_pose_for(env, body, pick_pose, (target_pose[0], g.quat_from_yaw(folded)))
