"""The PyBullet world: one DIRECT client, the ground and workspace, bodies, stepping.

All limits are counted in simulation steps (never wall-clock time), so an episode behaves
the same on any machine. Units: metres, kilograms, seconds of simulated time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as p

#: Simulation rate of demos and evaluation (Ravens: 480 Hz).
SIM_HZ = 480
#: Settling rule after an action: every rigid object's base speed below this, m/s.
SETTLE_SPEED = 5e-3
#: Step budget of one settle (Ravens has no cap; 4 s of simulated time here).
SETTLE_MAX_STEPS = 4 * SIM_HZ
#: Colours (RGB in [0, 1]) of the static scene.
WORKSPACE_RGBA = (0.2, 0.2, 0.2, 1.0)


@dataclass
class BodyInfo:
    """What the world knows about a task body.

    ``size`` is the axis-aligned size (metres) of the body's bounding box in its own frame,
    as used by the zone metric and reported in ``info``; ``category`` is ``"fixed"``,
    ``"rigid"`` (graspable) or ``"deformable"``.
    """

    size: np.ndarray
    category: str
    name: str = ""
    # Extra (offset, size) boxes describing the footprint, in the body frame.
    meta: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Part:
    """One primitive of a body's visual or collision geometry, in the body frame.

    ``kind``: "box" (``size``: full extents, m), "cylinder" (``radius``, ``length`` m, axis
    along the part's z) or "sphere" (``radius`` m). ``position`` (m) and ``quaternion`` (xyzw)
    place the part's frame in the body frame. ``rgba``: colour of a visual part (default:
    the body's colour).
    """

    kind: str
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 0.0
    length: float = 0.0
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quaternion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    rgba: tuple[float, float, float, float] | None = None


_GEOM = {"box": p.GEOM_BOX, "cylinder": p.GEOM_CYLINDER, "sphere": p.GEOM_SPHERE}


class World:
    """A PyBullet physics client with the Ravens ground plane and workspace."""

    def __init__(self, hz: int = SIM_HZ):
        self.hz = int(hz)
        self.client = p.connect(p.DIRECT)
        self.steps = 0
        self.bodies: dict[int, BodyInfo] = {}
        self._shape_cache: dict = {}
        #: Called with ``self.steps`` after every simulation step when set (the env's video
        #: capture during a primitive); None, the default, costs one attribute test per step.
        self.on_step: Callable[[int], None] | None = None

    # ---------------------------------------------------------------- lifecycle
    def reset(self) -> None:
        """Empty the world: ground plane, workspace slab, gravity, time step."""
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0, 0, -9.8, physicsClientId=c)
        p.setTimeStep(1.0 / self.hz, physicsClientId=c)
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        self.bodies = {}
        self._shape_cache = {}
        self.steps = 0
        # Ground: an infinite collision plane at z = -0.001. Below z = 0 it never enters a
        # height map, so it is not drawn: a body created without a visual shape is drawn by
        # TinyRenderer from its collision shape (an infinite plane filling every camera
        # image, measured at 60% of a three-camera render), so the ground gets an explicit
        # visual instead, one 0.1 mm sphere 10 m below the table that no camera sees.
        ground_col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
        ground_vis = p.createVisualShape(p.GEOM_SPHERE, radius=1e-4, visualFramePosition=[0, 0, -10],
                                         rgbaColor=[0, 0, 0, 1], physicsClientId=c)
        self.ground = p.createMultiBody(0, ground_col, ground_vis, basePosition=[0, 0, -0.001], physicsClientId=c)
        # Workspace: dark grey 0.5 m x 1 m visual, its collision top at z = 0.
        ws_col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[1.0, 1.5, 0.005], physicsClientId=c)
        ws_vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=[0.25, 0.5, 0.0005], rgbaColor=WORKSPACE_RGBA,
            visualFramePosition=[0, 0, 0.0045], physicsClientId=c,
        )
        self.workspace = p.createMultiBody(
            0, ws_col, ws_vis, basePosition=[0.5, 0, -0.005], physicsClientId=c
        )

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    # ---------------------------------------------------------------- stepping
    def step(self) -> None:
        """Advance the simulation by exactly one step."""
        p.stepSimulation(physicsClientId=self.client)
        self.steps += 1
        if self.on_step is not None:
            self.on_step(self.steps)

    def movable_bodies(self) -> list[int]:
        return [b for b, info in self.bodies.items() if info.category != "fixed"]

    def settle(self, max_steps: int = SETTLE_MAX_STEPS, speed: float = SETTLE_SPEED) -> bool:
        """Step until every movable body's base linear speed is below ``speed`` (m/s).

        Always takes at least one step. Returns False when ``max_steps`` ran out first.
        """
        bodies = self.movable_bodies()
        c = self.client
        for _ in range(max_steps):
            self.step()
            if all(
                np.linalg.norm(p.getBaseVelocity(b, physicsClientId=c)[0]) < speed for b in bodies
            ):
                return True
        return False

    # ---------------------------------------------------------------- bodies
    def _collision_boxes(self, boxes):
        key = ("col", tuple((tuple(np.round(s, 6)), tuple(np.round(o, 6))) for s, o in boxes))
        if key not in self._shape_cache:
            self._shape_cache[key] = p.createCollisionShapeArray(
                shapeTypes=[p.GEOM_BOX] * len(boxes),
                halfExtents=[list(np.asarray(s) / 2) for s, _ in boxes],
                collisionFramePositions=[list(o) for _, o in boxes],
                physicsClientId=self.client,
            )
        return self._shape_cache[key]

    def add_boxes(
        self,
        boxes,
        pose,
        rgba,
        mass: float = 0.1,
        friction: float = 0.5,
        category: str = "rigid",
        name: str = "",
        size=None,
        collision_boxes=None,
        visual: bool = True,
        collision: bool = True,
    ) -> int:
        """Add a body made of boxes.

        ``boxes`` is a list of ``(size_xyz, offset_xyz)`` in the body frame (metres);
        ``pose`` is ``(position, quaternion xyzw)``; ``mass`` 0 or ``category="fixed"``
        makes the body static. ``size`` (the bounding-box size reported in ``info``)
        defaults to the bounding box of the boxes. ``collision_boxes`` overrides the
        collision geometry (defaults to ``boxes``).
        """
        c = self.client
        col = -1
        if collision:
            col = self._collision_boxes(collision_boxes if collision_boxes is not None else boxes)
        vis = -1
        if visual:
            vis = p.createVisualShapeArray(
                shapeTypes=[p.GEOM_BOX] * len(boxes),
                halfExtents=[list(np.asarray(s) / 2) for s, _ in boxes],
                visualFramePositions=[list(o) for _, o in boxes],
                rgbaColors=[list(rgba)] * len(boxes),
                physicsClientId=c,
            )
        fixed = category == "fixed" or mass == 0
        body = p.createMultiBody(
            baseMass=0 if fixed else mass,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=list(pose[0]),
            baseOrientation=list(pose[1]),
            physicsClientId=c,
        )
        if collision:
            p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=c)
        if size is None:
            lo = np.min([np.asarray(o) - np.asarray(s) / 2 for s, o in boxes], axis=0)
            hi = np.max([np.asarray(o) + np.asarray(s) / 2 for s, o in boxes], axis=0)
            size = hi - lo
        self.bodies[body] = BodyInfo(np.asarray(size, dtype=np.float64), "fixed" if fixed else category, name)
        return body

    def add_mesh(
        self,
        obj_path: str,
        pose,
        rgba,
        size,
        scale=(1.0, 1.0, 1.0),
        mass: float = 0.1,
        friction: float = 0.5,
        category: str = "rigid",
        name: str = "",
        collision: bool = True,
        concave: bool = False,
    ) -> int:
        """Add a body from an OBJ mesh (generated by the project's own asset code)."""
        c = self.client
        col = -1
        if collision:
            flags = p.GEOM_FORCE_CONCAVE_TRIMESH if concave else 0
            col = p.createCollisionShape(
                p.GEOM_MESH, fileName=str(obj_path), meshScale=list(scale), flags=flags, physicsClientId=c
            )
        vis = p.createVisualShape(
            p.GEOM_MESH, fileName=str(obj_path), meshScale=list(scale), rgbaColor=list(rgba), physicsClientId=c
        )
        fixed = category == "fixed" or mass == 0
        body = p.createMultiBody(
            0 if fixed else mass, col, vis, list(pose[0]), list(pose[1]), physicsClientId=c
        )
        if collision:
            p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=c)
        self.bodies[body] = BodyInfo(np.asarray(size, dtype=np.float64), "fixed" if fixed else category, name)
        return body

    def _shape(self, spec, visual: bool, rgba) -> int:
        """A pybullet visual or collision shape from a ``Part`` (one shape, no frame offset), a
        list of ``Part`` (one compound shape array) or an OBJ path; -1 for None."""
        c = self.client
        if spec is None:
            return -1
        if isinstance(spec, (str, Path)):
            if visual:
                return p.createVisualShape(p.GEOM_MESH, fileName=str(spec), rgbaColor=list(rgba), physicsClientId=c)
            return p.createCollisionShape(p.GEOM_MESH, fileName=str(spec), physicsClientId=c)
        if isinstance(spec, Part):
            if spec.kind not in _GEOM:
                raise ValueError(f"Part.kind: expected one of {sorted(_GEOM)}, got {spec.kind!r}")
            kw = {"box": {"halfExtents": [v / 2 for v in spec.size]}, "sphere": {"radius": spec.radius}}.get(
                spec.kind, {"radius": spec.radius, ("length" if visual else "height"): spec.length})
            if visual:
                return p.createVisualShape(_GEOM[spec.kind], rgbaColor=list(spec.rgba or rgba), physicsClientId=c, **kw)
            return p.createCollisionShape(_GEOM[spec.kind], physicsClientId=c, **kw)
        parts = list(spec)
        for q in parts:
            if q.kind not in _GEOM:
                raise ValueError(f"Part.kind: expected one of {sorted(_GEOM)}, got {q.kind!r}")
        common = dict(
            shapeTypes=[_GEOM[q.kind] for q in parts],
            halfExtents=[[v / 2 for v in q.size] for q in parts],
            radii=[float(q.radius) for q in parts],
            lengths=[float(q.length) for q in parts],
            physicsClientId=c,
        )
        if visual:
            return p.createVisualShapeArray(
                visualFramePositions=[list(q.position) for q in parts],
                visualFrameOrientations=[list(q.quaternion) for q in parts],
                rgbaColors=[list(q.rgba or rgba) for q in parts], **common,
            )
        return p.createCollisionShapeArray(
            collisionFramePositions=[list(q.position) for q in parts],
            collisionFrameOrientations=[list(q.quaternion) for q in parts], **common,
        )

    def add_parts(
        self,
        pose,
        size,
        visual,
        collision=None,
        rgba=(1.0, 1.0, 1.0, 1.0),
        mass: float = 0.1,
        friction: float | None = 0.5,
        category: str = "rigid",
        name: str = "",
    ) -> int:
        """Add a body whose visual and collision geometry are given separately.

        ``visual`` / ``collision``: a ``Part``, a list of ``Part`` (a compound) or the path of
        an OBJ mesh generated by the project's asset code; ``collision=None`` makes a
        visual-only body. ``size`` (m) is the bounding-box size reported in ``info``;
        ``mass`` 0 or ``category="fixed"`` makes the body static; ``friction`` (lateral)
        is set on bodies with a collision shape unless None.
        """
        if visual is None:
            raise ValueError("add_parts: visual is required (a body without one is drawn from its collision shape)")
        col = self._shape(collision, visual=False, rgba=rgba)
        vis = self._shape(visual, visual=True, rgba=rgba)
        fixed = category == "fixed" or mass == 0
        body = p.createMultiBody(
            0 if fixed else mass, col, vis, list(pose[0]), list(pose[1]), physicsClientId=self.client
        )
        if col >= 0 and friction is not None:
            p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=self.client)
        self.bodies[body] = BodyInfo(np.asarray(size, dtype=np.float64), "fixed" if fixed else category, name)
        return body

    def remove(self, body: int) -> None:
        p.removeBody(body, physicsClientId=self.client)
        self.bodies.pop(body, None)

    # ---------------------------------------------------------------- state
    def get_pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        return np.array(pos), np.array(quat)

    def aabb(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned bounding box (min xyz, max xyz) of a body, metres."""
        lo, hi = p.getAABB(body, physicsClientId=self.client)
        return np.array(lo), np.array(hi)

    def set_pose(self, body: int, pose) -> None:
        p.resetBasePositionAndOrientation(body, list(pose[0]), list(pose[1]), physicsClientId=self.client)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def object_info(self) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Every task body's (position m, quaternion xyzw, size m): the ground-truth state."""
        return {b: (*self.get_pose(b), info.size.copy()) for b, info in self.bodies.items()}
