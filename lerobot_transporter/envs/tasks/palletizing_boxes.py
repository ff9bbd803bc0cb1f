"""palletizing-boxes: stack 18 boxes on a pallet, one spawned at a time, layers transposed.

Scene (Ravens' ``ravens/tasks/palletizing_boxes.py``): a fixed light-wood pallet of 0.30 x 0.25 x 0.0375 m at (0.5, 0.25) with
yaw 0, built from boxes (a deck of slats on three stringers, its top at z = 0.0375). The
stack is a 0.19 m cube of ``STACK_DIM`` = (2, 3, 3) boxes with 1 cm margins, so each box is
0.09 x 0.0567 x 0.0567 m; x and y are swapped before every layer, so layer 0 is 3 x 2
boxes of 0.0567 x 0.09 and the layers alternate. Boxes are "random brown" (brown times one
shade ~ U(0.5, 1.5), clipped), 0.1 kg.

Goal: the zone metric over all 18 boxes (45 sample points each) in the pallet zone
(0.30 x 0.25, pallet frame), max reward 1; targets are the stacked poses with an identity
match, so the oracle places every box at its own stacked pose.

Order: the time-reversed depalletizing order of Ravens. With every box at its stacked
pose, repeatedly draw a uniform pixel among those within 3 cm of the top of the stack and
remove the box there; the reversed removal list is the spawn order (bottom layer first,
random order within a layer). Ravens renders the oracle camera for this; here the same
top-down height map is rasterised analytically on the 3.125 mm pixel grid (the stack is
axis-aligned), which samples the same distribution without 18 renders.

Spawning: whenever no box lies in the spawn half (y in (-0.5, 0)), the next box in the
order is placed at (0.5, -0.25), resting on the table, with yaw ~ U(0, 2 pi). Boxes not yet
spawned wait parked side by side 10 m away in -y on the ground plane, outside every render,
made static (mass 0) until spawned so that they cost the physics nothing.

Deliberate choices, differing from Ravens:

* Spawning runs in the ``after_step`` hook (after the action has settled, before the
  reward), and at reset. Ravens runs it from inside ``reward()`` and then steps 480 fixed
  simulation steps on every call, spawn or not; here the spawned box is set down resting
  and the world's speed rule (``World.settle``) settles it, usually in a few steps.
* No termination quirk by default: Ravens clears the goals (ending the episode) on the first
  reward call after the last spawn, so the agent gets exactly one action after the final
  spawn, stacked or not. Here the episode runs on until success or ``max_steps`` (30 actions
  for 18 boxes), so a toppled box can still be put back; ``episode_end="ravens"``
  (``--env.episode_end=ravens``) ends it where Ravens does, the protocol behind the paper's
  numbers. An oracle episode that stacks every box with the action after its spawn
  (18 actions) ends the same either way.
* Target z: each layer rests on the one below (pallet top + k box heights). Ravens adds
  a 1 cm vertical margin per layer and a +0.03 m offset that float the targets above the
  pallet mesh; z is never scored and the place descends until contact, so this only moves
  the oracle's descent start, not the outcome.
* The oracle uses the boxes' 180-degree symmetry: it places with the stacked yaw or that
  yaw + pi, whichever is nearer the box's current yaw (at most a 90-degree wrist turn
  instead of up to 180), which the zone metric cannot tell apart.
"""

from __future__ import annotations

import numpy as np

from ... import geometry as g
from ...schema import PIXEL_SIZE
from .base import COLORS, Goal, Task, object_points

#: Pallet pose (world) and the zone it defines.
PALLET_POSITION = np.array([0.5, 0.25, 0.02])
PALLET_SIZE = np.array([0.30, 0.25, 0.0375])
ZONE_SIZE = (0.30, 0.25, 0.25)
#: Stack: outer size (m), boxes per axis before the first transpose, margin between boxes.
STACK_SIZE = np.array([0.19, 0.19, 0.19])
STACK_DIM = (2, 3, 3)
STACK_MARGIN = 0.01
#: Where a box is spawned (x, y); it rests on the table there.
SPAWN_XY = (0.5, -0.25)
#: Boxes not yet spawned wait parked at this y (m), side by side along x.
PARK_OFFSET_Y = -10.0
#: Depalletizing: pixels within this of the stack's top height are candidates (m).
TOP_TOLERANCE = 0.03
BOX_MASS = 0.1
PALLET_RGBA = (0.78, 0.62, 0.42, 1.0)


def pallet_boxes() -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """The pallet's (size, offset) boxes in its frame (origin at world z = 0.02).

    A deck of five slats (along y) on three stringers (along x); the whole spans
    0.30 x 0.25 x 0.0375 m with its
    bottom on the table (frame z = -0.02) and its top at frame z = 0.0175.
    """
    sx, sy, sz = PALLET_SIZE
    z0 = -PALLET_POSITION[2]
    deck_t = 0.0125
    stringer_h = sz - deck_t
    boxes = []
    for y in (-sy / 2 + 0.02, 0.0, sy / 2 - 0.02):
        boxes.append(((sx, 0.04, stringer_h), (0.0, y, z0 + stringer_h / 2)))
    n_slats, slat_w = 5, 0.05
    gap = (sx - n_slats * slat_w) / (n_slats - 1)
    for i in range(n_slats):
        x = -sx / 2 + slat_w / 2 + i * (slat_w + gap)
        boxes.append(((slat_w, sy, deck_t), (x, 0.0, z0 + stringer_h + deck_t / 2)))
    return boxes


def pallet_top_z() -> float:
    """World z of the pallet's top surface."""
    return float(PALLET_SIZE[2])


def stack_layout() -> list[tuple[np.ndarray, np.ndarray]]:
    """The 18 stacked boxes as (size, world position), in Ravens' creation order.

    Before every layer the box counts and the box size swap x and y (layers transposed).
    """
    dim = list(STACK_DIM)
    size = (STACK_SIZE - (np.array(dim) - 1) * STACK_MARGIN) / np.array(dim)
    out = []
    top = pallet_top_z()
    for z in range(dim[2]):
        dim[0], dim[1] = dim[1], dim[0]
        size[0], size[1] = size[1], size[0]
        for y in range(dim[1]):
            for x in range(dim[0]):
                pos = np.array(
                    [
                        (x + 0.5) * size[0] + x * STACK_MARGIN - STACK_SIZE[0] / 2 + PALLET_POSITION[0],
                        (y + 0.5) * size[1] + y * STACK_MARGIN - STACK_SIZE[1] / 2 + PALLET_POSITION[1],
                        top + (z + 0.5) * size[2],
                    ]
                )
                out.append((size.copy(), pos))
    return out


def depalletizing_order(layout, rng) -> list[int]:
    """Indices of ``layout`` in time-reversed depalletizing order (first = bottom layer).

    Rasterises the stack's top-down height map on the pixel grid, draws a uniform pixel
    among those within ``TOP_TOLERANCE`` of the maximum height, removes the box under it,
    repeats; returns the removal order reversed.
    """
    lo = np.min([p[:2] - s[:2] / 2 for s, p in layout], axis=0) - PIXEL_SIZE
    hi = np.max([p[:2] + s[:2] / 2 for s, p in layout], axis=0) + PIXEL_SIZE
    xs = np.arange(lo[0], hi[0], PIXEL_SIZE)
    ys = np.arange(lo[1], hi[1], PIXEL_SIZE)
    X, Y = np.meshgrid(xs, ys)
    footprints = []
    for s, p in layout:
        footprints.append((np.abs(X - p[0]) < s[0] / 2) & (np.abs(Y - p[1]) < s[1] / 2))
    tops = np.array([p[2] + s[2] / 2 for s, p in layout])
    remaining = list(range(len(layout)))
    removed = []
    while remaining:
        height = np.zeros(X.shape)
        owner = np.full(X.shape, -1)
        for i in sorted(remaining, key=lambda i: tops[i]):
            height[footprints[i]] = tops[i]
            owner[footprints[i]] = i
        cand = np.flatnonzero((owner >= 0) & (height > height.max() - TOP_TOLERANCE))
        box = int(owner.flat[int(rng.choice(cand))])
        remaining.remove(box)
        removed.append(box)
    return removed[::-1]


def set_parked(world, body: int, parked: bool) -> None:
    """Make a parked box static (mass 0) or dynamic again (``BOX_MASS``).

    Eighteen resting dynamic boxes would cost the solver about as much as the rest of the
    scene on every step; static ones against the static ground cost nothing.
    """
    import pybullet as p

    p.changeDynamics(body, -1, mass=0.0 if parked else BOX_MASS, physicsClientId=world.client)


def random_brown(rng) -> tuple[float, float, float, float]:
    shade = rng.random() + 0.5
    return (*np.clip(np.array(COLORS["brown"]) * shade, 0.0, 1.0), 1.0)


class PalletizingBoxes(Task):
    name = "palletizing-boxes"
    max_steps = 30
    description = "stack all the boxes on the pallet"
    max_objects = 19  # 18 boxes + the pallet
    #: Reward calls so far, and the count at the last box's spawn (``episode_end="ravens"``);
    #: ``reset`` starts both again.
    reward_calls: int = 0
    last_spawn_call: int | None = None

    def reset(self, env) -> None:
        super().reset(env)
        world = env.world
        ident = np.array([0.0, 0.0, 0.0, 1.0])
        self.pallet_pose = (PALLET_POSITION.copy(), ident.copy())
        self.pallet = world.add_boxes(
            pallet_boxes(), self.pallet_pose, PALLET_RGBA, category="fixed", name="pallet", size=PALLET_SIZE
        )
        layout = stack_layout()
        boxes, targets, points = [], [], {}
        for k, (size, pos) in enumerate(layout):
            # Parked side by side on the ground plane (its top is at z = -0.001).
            park = (np.array([0.2 * k, PARK_OFFSET_Y, size[2] / 2 - 0.001]), ident.copy())
            body = world.add_boxes(
                [(tuple(size), (0.0, 0.0, 0.0))], park, random_brown(env.rng), mass=BOX_MASS, name="box"
            )
            set_parked(world, body, True)
            boxes.append(body)
            targets.append((pos.copy(), ident.copy()))
            points[body] = object_points(size)
        order = depalletizing_order(layout, env.rng)
        self.boxes = [boxes[i] for i in order]
        targets = [targets[i] for i in order]
        self.box_sizes = {boxes[i]: layout[i][0] for i in range(len(layout))}
        self.to_spawn = list(self.boxes)
        self.reward_calls = 0
        self.last_spawn_call = None
        self.goals.append(
            Goal(
                objects=[(b, 0.0) for b in self.boxes],
                matches=np.eye(len(self.boxes), dtype=bool),
                targets=targets,
                replace=False,
                rotations=True,
                metric="zone",
                max_reward=1.0,
                zone=(self.pallet_pose, ZONE_SIZE[:2]),
                points=points,
            )
        )
        self.spawn_box(env, settle=False)  # the env settles after reset

    # ---------------------------------------------------------------- spawning
    def spawn_half_empty(self, env) -> bool:
        for body in self.boxes:
            y = env.world.get_pose(body)[0][1]
            if -0.5 < y < 0.0:
                return False
        return True

    def spawn_box(self, env, settle: bool = True) -> bool:
        """Spawn the next box if the spawn half is empty; returns whether one spawned."""
        if not self.to_spawn or not self.goals or not self.spawn_half_empty(env):
            return False
        body = self.to_spawn.pop(0)
        if not self.to_spawn:
            self.last_spawn_call = self.reward_calls
        yaw = float(env.rng.random() * 2 * np.pi)
        z = self.box_sizes[body][2] / 2 + 0.0005
        set_parked(env.world, body, False)
        env.world.set_pose(body, (np.array([SPAWN_XY[0], SPAWN_XY[1], z]), g.quat_from_yaw(yaw)))
        if settle:
            env.world.settle()
        return True

    def after_step(self, env) -> None:
        self.spawn_box(env)

    def reward(self, env) -> float:
        reward = super().reward(env)
        self.reward_calls += 1
        return reward

    def done(self) -> bool:
        """Solved, or (``episode_end="ravens"``) the first action after the last spawn is done.

        The last box spawns after action k (counted as reward call k - 1, before the reward);
        Ravens ends the episode at the next reward call, k + 1.
        """
        if super().done():
            return True
        return (self.episode_end == "ravens" and self.last_spawn_call is not None
                and self.reward_calls > self.last_spawn_call + 1)

    # ---------------------------------------------------------------- oracle
    def place_pose_for(self, env, body: int, pick_pose, target_pose):
        """Target pose or its half-turn (the box's symmetry), whichever is nearer in yaw."""
        yaw = g.yaw_from_quat(env.world.get_pose(body)[1])
        t_yaw = g.yaw_from_quat(target_pose[1])
        if abs(np.angle(np.exp(1j * (yaw - t_yaw)))) > np.pi / 2:
            t_yaw = t_yaw + np.pi
        return super().place_pose_for(env, body, pick_pose, (target_pose[0], g.quat_from_yaw(t_yaw)))


__all__ = ["PalletizingBoxes", "stack_layout", "depalletizing_order", "pallet_boxes"]
