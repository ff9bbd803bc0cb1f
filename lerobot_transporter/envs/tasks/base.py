"""The shared ``Task`` base: goals, the paper's reward metrics, and the stochastic oracle.

A task module defines the scene (``reset``), its goals and anything task-specific; this
base supplies what every Ravens task shares, as in the original Ravens:

* **Goals** are consumed in order. Each holds objects (with their rotational symmetry),
  allowed targets, a match matrix, the metric and the reward it is worth.
* **Pose metric**: an object counts when any allowed target is within ``pos_eps`` in x, y
  and, when the object has a symmetry > 0, within ``rot_eps`` in yaw modulo that symmetry.
  Partial credit per object. z is never checked.
* **Zone metric**: the fraction of an object's 2 cm grid points inside the zone box.
* **Oracle**: farthest object first; pick pixel sampled uniformly over the object's visible
  mask (top-down orthographic view); pick pose = that pixel's top-surface point with the
  identity quaternion; place pose = target pose composed with the object-to-pick offset.
  ``oracle="deterministic"`` picks instead the visible pixel nearest the object's origin, so
  the pick is fixed relative to the object and the place relative to the target (the paper's
  deterministic demonstrations, its 2DoF block-insertion table); the default ``"stochastic"``
  is the paper's usual oracle.

This module imports neither pybullet nor torch: tasks talk to the simulator through the
env's ``world`` (bodies and poses) and ``render_oracle()`` (top-down maps).

Units: metres, radians; poses are (position, quaternion xyzw) in the world frame.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ... import geometry as g
from ...schema import PIXEL_SIZE, SPLITS, Pose, encode_action

#: The demonstrators: ``stochastic`` (pick pixel uniform over the visible mask, the paper's) and
#: ``deterministic`` (the visible pixel nearest the object's origin).
ORACLES = ("stochastic", "deterministic")
#: Where an episode ends: ``"full"`` when the task is solved or at ``max_steps``;
#: ``"ravens"`` also wherever the Ravens repository ends it earlier (only palletizing-boxes
#: does: the first action after its last box has spawned, stacked or not).
EPISODE_ENDS = ("full", "ravens")


def resolve_split(split: str, mode: str | None, default: str, where: str, alias: str = "mode") -> str:
    """The object split given ``split`` and ``mode``, its deprecated alias (warns).

    ``mode`` wins when ``split`` is at its ``default``; both given and different is an error.
    ``where`` names the argument's owner in the messages (``RavensEnv``, ``env`` ...), ``alias``
    the old name.
    """
    if mode is None:
        return split
    warnings.warn(f"{where}: `{alias}` (the object split) is deprecated, use `split` instead", FutureWarning,
                  stacklevel=3)
    if split != default and split != mode:
        raise ValueError(f"{where}: got split={split!r} and its deprecated alias {alias}={mode!r}; pass only split")
    return mode


#: Task/oracle bounds (z up to 0.30 m, the agent's heightmap uses 0.28 m).
TASK_BOUNDS = np.array([[0.25, 0.75], [-0.5, 0.5], [0.0, 0.30]])
#: Grid spacing of the zone metric's object sample points (m).
ZONE_POINT_SPACING = 0.02

#: Tableau palette (RGB in [0, 1]) used by every task, as in Ravens.
COLORS = {
    "blue": (78 / 255, 121 / 255, 167 / 255),
    "red": (255 / 255, 87 / 255, 89 / 255),
    "green": (89 / 255, 169 / 255, 79 / 255),
    "orange": (242 / 255, 142 / 255, 43 / 255),
    "yellow": (237 / 255, 201 / 255, 72 / 255),
    "purple": (176 / 255, 122 / 255, 161 / 255),
    "pink": (255 / 255, 157 / 255, 167 / 255),
    "cyan": (118 / 255, 183 / 255, 178 / 255),
    "brown": (156 / 255, 117 / 255, 95 / 255),
    "gray": (186 / 255, 176 / 255, 172 / 255),
}


def rgba(name: str, alpha: float = 1.0) -> tuple[float, float, float, float]:
    return (*COLORS[name], alpha)


@dataclass
class Goal:
    """One goal of a task.

    ``objects``: body ids with their symmetry (radians; 2*pi none, 0 rotation ignored).
    ``matches``: bool (n_objects, n_targets), which targets each object may go to.
    ``targets``: target poses. ``replace``: a target may take several objects.
    ``rotations``: the oracle places with the target's rotation (False: identity).
    ``metric``: ``"pose"`` or ``"zone"``; ``zone``: (zone pose, zone size (x, y) m) and
    ``points``: per object, its sample points (N, 3) in the object frame, for the zone
    metric. ``max_reward``: what completing this goal adds to the total.
    """

    objects: list[tuple[int, float]]
    matches: np.ndarray
    targets: list[tuple[np.ndarray, np.ndarray]]
    replace: bool
    rotations: bool
    metric: str
    max_reward: float
    zone: tuple | None = None
    points: dict[int, np.ndarray] = field(default_factory=dict)
    zone_z_max: float = 0.30


def object_points(size) -> np.ndarray:
    """The zone metric's sample points of a box of ``size`` (m): a 2 cm grid from -d/2.

    Returns (N, 3) points in the object frame (Ravens' ``get_object_points``).
    """
    axes = [np.arange(-d / 2, d / 2, ZONE_POINT_SPACING) for d in np.asarray(size, dtype=np.float64)]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([a.reshape(-1) for a in grid], axis=1)


class Task:
    """Base of every Ravens task. Subclasses set the class attributes and ``reset``."""

    #: Registered name (also the ``--env.task`` value).
    name: str = ""
    #: Episode limit in env steps (one step = one primitive).
    max_steps: int = 10
    #: ``"suction"`` or ``"spatula"``.
    end_effector: str = "suction"
    #: ``"pick_place"`` or ``"push"``.
    primitive: str = "pick_place"
    #: Position tolerance of the pose metric (m) and rotation tolerance (radians).
    pos_eps: float = 0.01
    rot_eps: float = np.deg2rad(15)
    #: Lift height of the pick-and-place primitive (m).
    lift_height: float = 0.32
    #: Speed (rad per step) of the arm while holding an object.
    hold_speed: float = 0.01
    #: The oracle keeps the full 6D object orientation (else yaw only).
    sixdof: bool = False
    #: Language goal (LeRobot's ``task`` string).
    description: str = ""
    #: Largest number of task bodies in any episode (ground-truth state padding).
    max_objects: int = 8

    def __init__(self, split: str = "train", *, mode: str | None = None, oracle: str = "stochastic",
                 episode_end: str = "full"):
        split = resolve_split(split, mode, "train", type(self).__name__)
        if split not in SPLITS:
            raise ValueError(f"split: expected 'train', 'val' or 'test', got {split!r}")
        if oracle not in ORACLES:
            raise ValueError(f"oracle: expected one of {ORACLES}, got {oracle!r}")
        if episode_end not in EPISODE_ENDS:
            raise ValueError(f"episode_end: expected one of {EPISODE_ENDS}, got {episode_end!r}")
        #: Where episodes end (``EPISODE_ENDS``).
        self.episode_end = episode_end
        #: The object split (``schema.SPLITS``).
        self.split = split
        #: The demonstrator (``ORACLES``).
        self.oracle_kind = oracle
        self.goals: list[Goal] = []
        self.progress = 0.0
        self._rewards = 0.0

    @property
    def mode(self) -> str:
        """Deprecated alias of ``split``."""
        warnings.warn("Task.mode (the object split) is deprecated, use Task.split", FutureWarning, stacklevel=2)
        return self.split

    # ---------------------------------------------------------------- scene
    def reset(self, env) -> None:
        """Build the scene with ``env.world`` and ``env.rng``; subclasses call super()."""
        self.goals = []
        self.progress = 0.0
        self._rewards = 0.0

    def get_random_pose(self, env, size) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
        """A free pose for an object of footprint ``size`` (m), as Ravens' get_random_pose.

        Free space is read off the top-down segmentation (every task body is occupied,
        so is the border), eroded by the footprint's diagonal; a free pixel is drawn
        uniformly; z = size_z / 2; yaw ~ U[0, 2 pi). Returns (None, None) when full.
        """
        import cv2

        _, _, seg = env.render_oracle()
        free = np.ones(seg.shape, dtype=np.uint8)
        for body in env.world.bodies:
            free[seg == body] = 0
        free[0, :] = free[:, 0] = free[-1, :] = free[:, -1] = 0
        k = int(np.round(np.hypot(size[0], size[1]) / PIXEL_SIZE))
        if k > 1:
            free = cv2.erode(free, np.ones((k, k), np.uint8))
        idx = np.flatnonzero(free)
        if idx.size == 0:
            return None, None
        row, col = np.unravel_index(int(env.rng.choice(idx)), free.shape)
        xyz = g.pix_to_xyz((row, col), 0.0, TASK_BOUNDS)
        xyz[2] = size[2] / 2
        yaw = float(env.rng.random() * 2 * np.pi)
        return xyz, g.quat_from_yaw(yaw)

    def require_random_pose(self, env, size, what: str):
        """``get_random_pose``, failing with a clear error naming ``what`` when no space is free."""
        pose = self.get_random_pose(env, size)
        if pose[0] is None:
            raise RuntimeError(f"{self.name}: no free space for {what}")
        return pose

    # ---------------------------------------------------------------- reward
    def is_match(self, pose, target, symmetry: float) -> bool:
        """Pose metric: x, y within ``pos_eps`` and yaw within ``rot_eps`` mod symmetry."""
        dist = float(np.linalg.norm(np.asarray(pose[0])[:2] - np.asarray(target[0])[:2]))
        if dist >= self.pos_eps:
            return False
        err = g.yaw_error(g.yaw_from_quat(pose[1]), g.yaw_from_quat(target[1]), symmetry)
        return err < self.rot_eps

    def goal_score(self, env, goal: Goal) -> float:
        """Reward the current state earns towards ``goal`` (0 .. goal.max_reward)."""
        if goal.metric == "pose":
            hits = 0
            for i, (body, symmetry) in enumerate(goal.objects):
                pose = env.world.get_pose(body)
                if any(self.is_match(pose, goal.targets[j], symmetry) for j in np.flatnonzero(goal.matches[i])):
                    hits += 1
            return goal.max_reward * hits / max(1, len(goal.objects))
        if goal.metric == "zone":
            zone_pose, zone_size = goal.zone
            inv = g.pose_invert(zone_pose)
            inside = total = 0
            for body, pts in goal.points.items():
                pts_zone = g.transform_points(pts, g.pose_multiply(inv, env.world.get_pose(body)))
                ok = (
                    (np.abs(pts_zone[:, 0]) < zone_size[0] / 2)
                    & (np.abs(pts_zone[:, 1]) < zone_size[1] / 2)
                    & (pts_zone[:, 2] < goal.zone_z_max)
                )
                inside += int(ok.sum())
                total += len(pts)
            return goal.max_reward * inside / max(1, total)
        raise ValueError(f"goal.metric: expected 'pose' or 'zone', got {goal.metric!r}")

    def reward(self, env) -> float:
        """Reward of the last step: the change in total reward (progress + current goal)."""
        if not self.goals:
            return 0.0
        goal = self.goals[0]
        score = self.goal_score(env, goal)
        reward = self.progress + score - self._rewards
        self._rewards = self.progress + score
        if abs(goal.max_reward - score) < 0.01:
            self.progress += goal.max_reward
            self.goals.pop(0)
        return float(reward)

    @property
    def total_reward(self) -> float:
        return float(self._rewards)

    def done(self) -> bool:
        return not self.goals or self._rewards > 0.99

    # ---------------------------------------------------------------- oracle
    def _open_matches(self, env, goal: Goal) -> np.ndarray:
        matches = goal.matches.astype(bool).copy()
        if not goal.replace:
            for i, (body, symmetry) in enumerate(goal.objects):
                pose = env.world.get_pose(body)
                for j in np.flatnonzero(matches[i]):
                    if self.is_match(pose, goal.targets[j], symmetry):
                        matches[i, :] = False
                        matches[:, j] = False
                        break
        return matches

    def oracle_matches(self, env, goal: Goal) -> np.ndarray:
        """The (object, target) pairs the oracle may still use: ``_open_matches`` (objects
        and targets already matched are taken out). Tasks override it to narrow the choice."""
        return self._open_matches(env, goal)

    def oracle_poses(self, env) -> tuple[Pose, Pose] | None:
        """The stochastic demonstrator's next (pick, place) poses, or None when none.

        Randomness comes from ``env.oracle_rng`` (seeded with the episode).
        """
        if not self.goals:
            return None
        goal = self.goals[0]
        _, height, seg = env.render_oracle()
        matches = self.oracle_matches(env, goal)
        dists, nearest = [], []
        for i, (body, _) in enumerate(goal.objects):
            allowed = np.flatnonzero(matches[i])
            if allowed.size == 0:
                dists.append(-1.0)
                nearest.append(-1)
                continue
            xyz = env.world.get_pose(body)[0]
            d = [np.linalg.norm(np.asarray(goal.targets[j][0]) - xyz) for j in allowed]
            k = int(np.argmin(d))
            dists.append(float(d[k]))
            nearest.append(int(allowed[k]))
        pick_i = None
        for i in np.argsort(-np.asarray(dists), kind="stable"):
            if nearest[i] < 0:
                continue
            if np.any(seg == goal.objects[i][0]):
                pick_i = int(i)
                break
        if pick_i is None:
            return None
        row, col = self.pick_pixel(env, goal.objects[pick_i][0], seg)
        pick_pos = g.pix_to_xyz((row, col), height, TASK_BOUNDS)
        pick_pose = (pick_pos, np.array([0.0, 0.0, 0.0, 1.0]))
        place_pose = self.place_pose_for(env, goal.objects[pick_i][0], pick_pose, goal.targets[nearest[pick_i]])
        if not goal.rotations:
            place_pose = (place_pose[0], np.array([0.0, 0.0, 0.0, 1.0]))
        return Pose(*pick_pose), Pose(*place_pose)

    def pick_pixel(self, env, body: int, seg: np.ndarray) -> tuple[int, int]:
        """The oracle's pick pixel (row, col) on ``body``'s visible mask in ``seg``: uniform
        (``env.oracle_rng``) for the stochastic oracle; the mask pixel nearest the body's
        origin for the deterministic one (ties: the first in row-major order)."""
        mask = np.flatnonzero(seg == body)
        if self.oracle_kind == "deterministic":
            origin = np.asarray(g.xyz_to_pix(env.world.get_pose(body)[0], TASK_BOUNDS, clip=False), dtype=np.float64)
            rows, cols = np.unravel_index(mask, seg.shape)
            k = int(np.argmin((rows - origin[0]) ** 2 + (cols - origin[1]) ** 2))
            return int(rows[k]), int(cols[k])
        row, col = np.unravel_index(int(env.oracle_rng.choice(mask)), seg.shape)
        return int(row), int(col)

    def place_pose_for(self, env, body: int, pick_pose, target_pose):
        """Place pose = target pose composed with the object-to-pick offset."""
        obj_pos, obj_quat = env.world.get_pose(body)
        if not self.sixdof:
            obj_quat = g.quat_from_yaw(g.yaw_from_quat(obj_quat))
        obj_to_pick = g.pose_multiply(g.pose_invert((obj_pos, obj_quat)), pick_pose)
        return g.pose_multiply(target_pose, obj_to_pick)

    def oracle(self, env) -> np.ndarray | None:
        """The oracle's next action as the env's 14-number vector, or None."""
        poses = self.oracle_poses(env)
        return None if poses is None else encode_action(*poses)

    # ---------------------------------------------------------------- hooks
    def after_step(self, env) -> None:
        """Called after each action has settled, before the reward (e.g. spawning)."""
