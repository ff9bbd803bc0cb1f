"""Motion primitives parameterised by two poses: pick-and-place (suction) and push (spatula).

They follow the original Ravens primitives (Ravens' ``ravens/tasks/primitives.py``) with every limit in simulation
steps: each primitive ends within its step budget and reports whether it completed.
Poses are ``(position m, quaternion xyzw)`` of the tool tip in the world frame; offsets
such as the approach height are applied in the pose's own frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import pose_multiply, quat_from_yaw

#: Approach height above a pick or place pose (m).
APPROACH_HEIGHT = 0.32
#: Descent increment while looking for contact (m).
DESCENT_STEP = 0.001
#: How far below the commanded pose the descent may go before giving up (m).
MAX_OVERSHOOT = 0.04
#: Height above the expected contact where the slow 1 mm descent starts (m).
DESCENT_START = 0.05
#: Joint speed of the final descent (rad per step).
DESCENT_SPEED = 0.002
#: Straight lift of the cup after a release, before the retreat (m).
RELEASE_CLEARANCE = 0.03
#: Step budget of one movej call (simulation steps; 2 s at 480 Hz).
MOVE_MAX_STEPS = 960
#: Step budget of a whole primitive (simulation steps; 15 s at 480 Hz).
PRIMITIVE_MAX_STEPS = 7200


@dataclass
class PrimitiveResult:
    """Outcome of one primitive: ``completed`` False means a budget ran out or IK failed."""

    completed: bool
    grasped: bool = False
    steps: int = 0
    message: str = ""


def _offset(pose, dz: float):
    return pose_multiply(pose, (np.array([0.0, 0.0, dz]), np.array([0.0, 0.0, 0.0, 1.0])))


class _Budget:
    def __init__(self, world, max_steps: int):
        self.world = world
        self.start = world.steps
        self.max_steps = max_steps

    @property
    def used(self) -> int:
        return self.world.steps - self.start

    def left(self) -> int:
        return max(0, self.max_steps - self.used)


def _move(robot, pose, budget: _Budget, speed: float, until=None) -> bool:
    """movep within the primitive's budget; one move may take ``MOVE_MAX_STEPS`` steps at
    the default speed of 0.01 rad/step, proportionally more at a slower speed."""
    left = budget.left()
    if left <= 0:
        return False
    per_move = int(MOVE_MAX_STEPS * max(1.0, 0.01 / speed))
    return robot.movep(pose, speed=speed, max_steps=min(per_move, left), until=until)


def _descend(robot, start_pose, floor_z: float, budget: _Budget, speed: float, expected_z: float) -> tuple[bool, bool]:
    """Lower the tool from ``start_pose`` in 1 mm steps until contact.

    As Ravens, with two changes that keep a placed object where it was put: the tool moves
    at ``speed`` to ``DESCENT_START`` above ``expected_z`` (where contact is expected)
    and only then descends in 1 mm steps at ``DESCENT_SPEED`` at most; and the arm stops at
    the first simulation step with contact (``until``) rather than finishing the current
    joint-space chunk. Ravens' full-speed chunks hit the table at about 1 m/s, pressing
    the object in so that it slides a centimetre or more on release.

    Returns (contact, ok): ``ok`` is False when a move ran out of steps.
    """
    contact = robot.ee.detect_contact
    target = start_pose
    start_z = min(float(start_pose[0][2]), expected_z + DESCENT_START)
    if start_z < float(start_pose[0][2]):
        target = _offset(start_pose, start_z - float(start_pose[0][2]))
    # The move to the start of the descent does not stop on contact: a held rope bead
    # touches its neighbours all the way there.
    if not _move(robot, target, budget, speed):
        return False, False
    slow = min(speed, DESCENT_SPEED)
    while not contact():
        target = _offset(target, -DESCENT_STEP)
        if target[0][2] < floor_z:
            return False, True
        if not _move(robot, target, budget, slow, until=contact):
            return False, False
    return True, True


def pick_place(
    world,
    robot,
    pick,
    place,
    graspable,
    height: float = APPROACH_HEIGHT,
    speed: float = 0.01,
    max_steps: int = PRIMITIVE_MAX_STEPS,
) -> PrimitiveResult:
    """Suction pick-and-place between two tool-tip poses.

    Approach above the pick (``APPROACH_HEIGHT``), descend until contact, suction on,
    lift by ``height``; (the step budget grows in proportion when ``speed``, the joint
    speed while holding, is below 0.01 rad/step, as for the rope); if something is held, descend from ``height`` above the place
    until the held object touches something, release, and retreat above the place.
    """
    budget = _Budget(world, int(max_steps * max(1.0, 0.01 / speed)))
    prepick = _offset(pick, APPROACH_HEIGHT)
    if not _move(robot, prepick, budget, 0.01):
        return PrimitiveResult(False, steps=budget.used, message="could not reach above the pick pose")
    floor = pick[0][2] - MAX_OVERSHOOT
    contact, ok = _descend(robot, prepick, floor, budget, 0.01, expected_z=float(pick[0][2]))
    if not ok:
        return PrimitiveResult(False, steps=budget.used, message="pick descent ran out of steps")
    robot.ee.activate(graspable)
    lift = _offset(pick, height)
    ok = _move(robot, lift, budget, speed)
    grasped = robot.ee.check_grasp()
    if not grasped:
        robot.ee.release()
        _move(robot, prepick, budget, 0.01)
        return PrimitiveResult(ok, grasped=False, steps=budget.used, message="nothing grasped")
    preplace = _offset(place, height)
    floor = place[0][2] - MAX_OVERSHOOT
    # The slow part of the descent starts DESCENT_START above where the held object could
    # first touch: the place height may be the surface under the target (a policy reads it
    # off the height map) rather than where the tip ends, so add how far the object hangs
    # below the tip.
    hang = max(0.0, float(robot.tip_pose()[0][2] - world.aabb(robot.ee.held_body)[0][2]))
    contact, ok = _descend(robot, preplace, floor, budget, speed, expected_z=float(place[0][2]) + hang)
    robot.ee.release()
    if not ok:
        return PrimitiveResult(False, grasped=True, steps=budget.used, message="place descent ran out of steps")
    # Lift the cup clear first: a long joint-space move from the released pose starts
    # sideways and drags the just-placed object by friction (1-2 cm on kit shapes).
    ok = _move(robot, _offset(robot.tip_pose(), RELEASE_CLEARANCE), budget, 0.01)
    ok = _move(robot, _offset(place, APPROACH_HEIGHT), budget, 0.01) and ok
    return PrimitiveResult(ok, grasped=True, steps=budget.used, message="" if ok else "retreat ran out of steps")


#: Height of the spatula tip during a push (m).
PUSH_HEIGHT = 0.005
#: Joint speed of the push's transit to above its start (rad per step), at 0.31 m where the
#: spatula cannot touch the settled pile: twice Ravens' 0.01 (the transit was a quarter of a
#: sweeping episode's simulation steps; benchmarks/results/sim_speed.md).
PUSH_TRANSIT_SPEED = 0.02


def push(world, robot, start, end, max_steps: int = PRIMITIVE_MAX_STEPS) -> PrimitiveResult:
    """Spatula push from ``start`` to ``end`` (only their x, y are used).

    As in Ravens: both ends at z = 0.005 m, the start moved 2 cm back and the end 5 cm
    short along the push direction, spatula yaw along the direction; above the start (at
    ``PUSH_TRANSIT_SPEED``, twice Ravens' speed), down, one slow straight move to the end,
    then up.
    """
    budget = _Budget(world, max_steps)
    p0 = np.array([start[0][0], start[0][1], PUSH_HEIGHT])
    p1 = np.array([end[0][0], end[0][1], PUSH_HEIGHT])
    d = p1 - p0
    length = float(np.linalg.norm(d))
    if length < 1e-6:
        return PrimitiveResult(True, steps=0, message="zero-length push")
    v = d / length
    p0 = p0 - 0.02 * v
    p1 = p1 - 0.05 * v
    rot = quat_from_yaw(float(np.arctan2(v[1], v[0])))
    over0 = np.array([p0[0], p0[1], 0.31])
    over1 = np.array([p1[0], p1[1], 0.31])
    ok = _move(robot, (over0, rot), budget, PUSH_TRANSIT_SPEED) and _move(robot, (p0, rot), budget, 0.01)
    if ok:
        ok = _move(robot, (p1, rot), budget, 0.003)
    ok = _move(robot, (over1, rot), budget, 0.01) and ok
    return PrimitiveResult(ok, steps=budget.used, message="" if ok else "push ran out of steps")
