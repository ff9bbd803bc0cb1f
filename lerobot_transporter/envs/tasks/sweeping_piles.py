"""sweeping-piles: push a pile of 50 small blocks into a 12 cm goal zone with a spatula.

Scene (Ravens' ``ravens/tasks/sweeping_piles.py``): a green, visual-only square outline (0.12 m outer, 0.108 m inner, a
6 mm border, 1 mm tall) at a random pose from ``get_random_pose`` over a 0.12 m footprint;
``N_BLOCKS`` = 50 red 1 cm cubes of 1 g, friction 0.5, at x ~ U(0.40, 0.60),
y ~ U(-0.10, 0.10), z = 0.01, yaw ~ U(0, 2 pi) (they may start overlapping and spread while
the reset settles, as in Ravens). End effector: the spatula; primitive: push, whose two
action poses are the push's start and end (only x, y are used).

Goal: the zone metric over all 50 blocks (one 2 cm-grid sample point each, at the cube's
(-5, -5, -5) mm corner, Ravens' ``get_object_points``) in the 0.12 x 0.12 zone, replace
True, no rotations, max reward 1.

Oracle. Ravens' generic oracle pushes from (a pixel on) the block farthest from the zone
centre to the zone centre; the push primitive starts 2 cm behind the start and stops 5 cm
short of the end, so the blade always stops 5 cm before the centre: only the first block or
two of the queue it gathers end inside, the rest stay at the edge, and pushes into a full
zone spill blocks out of the other side (Ravens solved 2 of 3 seeds on our machine).
Ours, measured and chosen:

* the block: the farthest from the zone centre among those whose sample point is still
  outside (Ravens: among all blocks); the push starts at a uniform pixel of its top-down
  mask, so demonstrations stay stochastic;
* far blocks (centre more than ``EDGE_BAND`` outside the zone's edge): pushed towards the
  centre with the blade's stop chosen from the queue it will gather (``blade_stop``): the
  blocks in its 6 cm corridor ahead are counted, the queue depth estimated (1.6 x their
  area over the 5 cm blade) and the blade stopped so the queue's front ends 1 cm inside the
  far side, between 5 cm before and 2 cm past the centre;
* blocks just outside an edge (``edge_push_end``): pushed straight in along the inward
  normal of the side(s) they lie beyond, only until their centre is 5 cm from the centre
  on that axis, so the blade barely enters the zone and the pile inside stays put.

Edge depth: with 4.5 cm, 19 of 20 seeds succeeded; seed 34 failed at 0.94 because one
late edge push, its blade only ~8 mm inside the nearly full zone, shoved the whole packed
pile 3-7 cm (a contact log shows only the blade touching blocks) and spilled six blocks
out of the far side. With 5 cm (the blade stops at the edge) all 20 seeds succeed.

Measured on seed 0 (orthographic heightmaps): a fixed push end 3 cm past the centre
(blade stops 2 cm before it) pushed the pile out of the far side and reached only 0.76 in
20 pushes; the queue-aware stop alone solved it in 16 pushes (the end game oscillated,
each push into the full zone spilling a block elsewhere); with the edge pushes, 10.

Physics: pybullet's default solver (50 iterations every step) is kept. A residual threshold
lets the solver stop once converged and made steps 2-3x cheaper (1.4 ms -> 0.5-0.6 ms with
the pile's ~200 resting contacts), but it changes outcomes: at 1e-4 the oracle ended seeds 52
and 186 one block short, at 1e-6 seeds 176 and 184 (98 of 100 seeds), all four solved with
the default; the speed-up is not worth oracle episodes lost.
"""

from __future__ import annotations

import numpy as np

from ... import geometry as g
from ...schema import Pose
from .base import TASK_BOUNDS, Goal, Task, object_points, rgba

N_BLOCKS = 50
BLOCK_SIZE = 0.01
BLOCK_MASS = 0.001
BLOCK_FRICTION = 0.5
ZONE_OUTER = 0.12
ZONE_INNER = 0.108
ZONE_HEIGHT = 0.001
#: Pile area (m): x and y ranges of the initial block positions.
PILE_X = (0.40, 0.60)
PILE_Y = (-0.10, 0.10)
#: With ``adaptive`` False: how far past the zone centre the push end is aimed (m); 0 is
#: Ravens' rule (the primitive stops 5 cm short, so the blade stops 5 cm before the centre).
END_OVERSHOOT = 0.0
#: The push primitive ends this far short of the commanded end point (m).
PUSH_STOP_SHORT = 0.05
#: Blade-stop model: half width of the corridor the 5 cm blade sweeps (m), the gap from the
#: blade's stop line to the first gathered block's centre (m), the depth each gathered
#: block adds to the queue (1 cm^2 over the 5 cm blade, times a packing factor of 1.6),
#: the margin kept inside the zone's far side, and the furthest stop past the centre.
CORRIDOR_HALF_WIDTH = 0.03
QUEUE_OFFSET = 0.0075
QUEUE_DEPTH_PER_BLOCK = 1.6 * BLOCK_SIZE * BLOCK_SIZE / 0.05
FAR_MARGIN = 0.01
MAX_STOP_PAST_CENTRE = 0.02
#: Edge pushes: blocks whose centre lies within EDGE_BAND outside the zone's edge are
#: pushed straight in until their centre is EDGE_DEPTH from the centre on that axis
#: (6 cm half size - 7 mm for the sample point's corner offset - 3 mm margin; a deeper
#: push, 4.5 cm, shoves a packed pile out of the far side, see the module doc).
EDGE_BAND = 0.03
EDGE_DEPTH = 0.05


def zone_bars(outer: float = ZONE_OUTER, inner: float = ZONE_INNER):
    """(size, offset) of the outline's four visual bars in the zone frame (on the table)."""
    w = (outer - inner) / 2
    c = outer / 2 - w / 2
    z = ZONE_HEIGHT / 2
    return [
        ((outer, w, ZONE_HEIGHT), (0.0, c, z)),
        ((outer, w, ZONE_HEIGHT), (0.0, -c, z)),
        ((w, inner, ZONE_HEIGHT), (c, 0.0, z)),
        ((w, inner, ZONE_HEIGHT), (-c, 0.0, z)),
    ]


class SweepingPiles(Task):
    name = "sweeping-piles"
    max_steps = 20
    end_effector = "spatula"
    primitive = "push"
    description = "push the pile of blocks into the green square"
    max_objects = N_BLOCKS + 1  # blocks + the zone outline
    #: See ``END_OVERSHOOT``; with ``adaptive`` and ``outside_only`` False and 0 here the
    #: oracle is Ravens' generic one.
    end_overshoot: float = END_OVERSHOOT
    #: Choose the push among blocks still outside the zone (Ravens: among all blocks).
    outside_only: bool = True
    #: Stop the blade where the blocks it gathers end inside the zone (see blade_stop).
    adaptive: bool = True

    def edge_push_end(self, env, body, zone_pose, start_xy):
        """For a block just outside the zone: the push end that moves it straight in.

        The block (centre within ``EDGE_BAND`` of the zone's edge) is pushed along the
        inward normal of the side(s) it lies beyond, just far enough that its centre ends
        ``EDGE_DEPTH`` from the zone centre on those axes; the blade barely enters the
        zone, so the pile already inside is hardly disturbed. The push runs from
        ``start_xy`` (a point on the block); returns the end point (x, y) to command (the
        primitive stops ``PUSH_STOP_SHORT`` short of it), or None for a
        block further out.
        """
        pos = env.world.get_pose(body)[0]
        q = g.transform_points(pos, g.pose_invert(zone_pose))
        if max(abs(q[0]), abs(q[1])) - ZONE_OUTER / 2 > EDGE_BAND:
            return None
        excess = np.maximum(np.abs(q[:2]) - EDGE_DEPTH, 0.0)
        travel = float(np.linalg.norm(excess))
        if travel < 1e-6:
            return None
        v_local = -np.sign(q[:2]) * excess / travel
        v = g.quat_rotate(zone_pose[1], [v_local[0], v_local[1], 0.0])[:2]
        # the blade front stops QUEUE_OFFSET behind the block's final centre
        return np.asarray(start_xy) + (travel - QUEUE_OFFSET + PUSH_STOP_SHORT) * v

    def blade_stop(self, env, start_xy, v, centre_xy) -> float:
        """Where (m along ``v`` from the zone centre) the blade's front should stop.

        Counts the blocks in the blade's corridor ahead of the push start (they gather in
        front of the blade as a packed queue), estimates the queue depth, and stops the
        blade so the queue's front rests ``FAR_MARGIN`` inside the far side of the zone;
        clipped to [-PUSH_STOP_SHORT, MAX_STOP_PAST_CENTRE].
        """
        u = np.array([-v[1], v[0]])
        along_c = float(np.dot(centre_xy - start_xy, v))
        n_ahead = 0
        for body in self.blocks:
            rel = env.world.get_pose(body)[0][:2] - start_xy
            a, lat = float(np.dot(rel, v)), float(np.dot(rel, u))
            if -BLOCK_SIZE <= a <= along_c + ZONE_OUTER / 2 and abs(lat) < CORRIDOR_HALF_WIDTH:
                n_ahead += 1
        depth = QUEUE_OFFSET + n_ahead * QUEUE_DEPTH_PER_BLOCK
        stop = ZONE_INNER / 2 - FAR_MARGIN - depth
        return float(np.clip(stop, -PUSH_STOP_SHORT, MAX_STOP_PAST_CENTRE))

    def reset(self, env) -> None:
        super().reset(env)
        world = env.world
        zone_pose = self.require_random_pose(env, (ZONE_OUTER, ZONE_OUTER, 0.0), "the zone")
        self.zone_pose = zone_pose
        self.zone = world.add_boxes(
            zone_bars(),
            zone_pose,
            rgba("green"),
            category="fixed",
            name="zone",
            size=(ZONE_OUTER, ZONE_OUTER, ZONE_HEIGHT),
            collision=False,
        )
        size = (BLOCK_SIZE,) * 3
        pts = object_points(size)
        self.blocks = []
        for _ in range(N_BLOCKS):
            x = env.rng.uniform(*PILE_X)
            y = env.rng.uniform(*PILE_Y)
            yaw = env.rng.uniform(0, 2 * np.pi)
            pose = (np.array([x, y, 0.01]), g.quat_from_yaw(yaw))
            body = world.add_boxes(
                [(size, (0.0, 0.0, 0.0))], pose, rgba("red"),
                mass=BLOCK_MASS, friction=BLOCK_FRICTION, name="block",
            )
            self.blocks.append(body)
        self.goals.append(
            Goal(
                objects=[(b, 0.0) for b in self.blocks],
                matches=np.ones((N_BLOCKS, 1), dtype=bool),
                targets=[zone_pose],
                replace=True,
                rotations=False,
                metric="zone",
                max_reward=1.0,
                zone=(zone_pose, (ZONE_OUTER, ZONE_OUTER)),
                points={b: pts for b in self.blocks},
            )
        )

    # ---------------------------------------------------------------- oracle
    def outside_blocks(self, env) -> list[int]:
        """Blocks whose zone sample point lies outside the zone."""
        goal = self.goals[0]
        inv = g.pose_invert(goal.zone[0])
        half = np.asarray(goal.zone[1]) / 2
        out = []
        for body, pts in goal.points.items():
            q = g.transform_points(pts, g.pose_multiply(inv, env.world.get_pose(body)))
            if not np.all((np.abs(q[:, 0]) < half[0]) & (np.abs(q[:, 1]) < half[1])):
                out.append(body)
        return out

    def oracle_poses(self, env):
        """Push from a pixel of the farthest outside block into the zone (see the module doc)."""
        if not self.goals:
            return None
        goal = self.goals[0]
        centre = np.asarray(goal.zone[0][0], dtype=np.float64)
        _, height, seg = env.render_oracle()
        candidates = (self.outside_blocks(env) if self.outside_only else []) or [b for b, _ in goal.objects]
        dists = [np.linalg.norm(env.world.get_pose(b)[0][:2] - centre[:2]) for b in candidates]
        for k in np.argsort(-np.asarray(dists), kind="stable"):
            body = candidates[int(k)]
            mask = np.flatnonzero(seg == body)
            if mask.size:
                break
        else:
            return None
        row, col = self.pick_pixel(env, body, seg)
        start = g.pix_to_xyz((row, col), height, TASK_BOUNDS)
        end = None
        if self.adaptive:
            end = self.edge_push_end(env, body, goal.zone[0], start[:2])
        if end is None:
            d = centre[:2] - start[:2]
            n = float(np.linalg.norm(d))
            v = d / n if n > 1e-9 else np.array([1.0, 0.0])
            if self.adaptive:
                reach = self.blade_stop(env, start[:2], v, centre[:2]) + PUSH_STOP_SHORT
            else:
                reach = self.end_overshoot
            end = centre[:2] + reach * v
        end = np.array([end[0], end[1], start[2]])
        ident = np.array([0.0, 0.0, 0.0, 1.0])
        return Pose(start, ident), Pose(end, ident)


__all__ = ["SweepingPiles", "zone_bars", "END_OVERSHOOT"]
