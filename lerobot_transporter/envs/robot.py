"""The UR5e arm with a suction gripper or a spatula, driven in an existing pybullet client.

Frames and units: world frame with the robot base at ``base_position`` (default the origin),
+z up, metres, radians, quaternions (x, y, z, w). Poses are ``(position, quaternion)`` of
the **tool tip** (see :mod:`lerobot_transporter.envs.assets.ur5e`): the identity quaternion
means the tool points straight down, a yaw rotates it about world z. A
:class:`lerobot_transporter.schema.Pose` is accepted wherever a pose is.

The robot never calls ``stepSimulation``: every simulated step goes through the
``step_fn`` the world hands in, so the world owns stepping and counts steps. All limits are
simulation-step budgets, never wall-clock time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection

import numpy as np
import pybullet as p

from ..geometry import quat_to_matrix
from .assets import ensure_assets, ur5e as spec
from .kinematics import solve_tip_ik

#: movej converges when every joint error is below this (rad), as in Ravens.
JOINT_TOLERANCE = 1e-2
#: solve_ik's local shortcut applies within this distance (m) and angle (rad) of the tip.
LOCAL_IK_RADIUS = 0.03
LOCAL_IK_ANGLE = 0.35
_TWO_PI = 2.0 * np.pi


def _as_pose(pose) -> tuple[np.ndarray, np.ndarray]:
    if hasattr(pose, "position") and hasattr(pose, "quaternion"):
        return np.asarray(pose.position, dtype=np.float64), np.asarray(pose.quaternion, dtype=np.float64)
    pos, quat = pose
    return np.asarray(pos, dtype=np.float64), np.asarray(quat, dtype=np.float64)


class UR5e:
    """A UR5e loaded into pybullet client ``client`` with a fixed base.

    ``end_effector`` is ``"suction"`` or ``"spatula"``; ``step_fn()`` must advance the
    simulation by exactly one ``stepSimulation``. pybullet joints 0..5 are the arm's
    revolute joints; ``tip_link`` (9) is the tool tip, ``spec.TOOL0_LINK`` (6) the flange.
    The constructor loads the arm and puts it at home (:meth:`reset`).
    """

    def __init__(
        self,
        client: int,
        step_fn: Callable[[], None],
        end_effector: str = "suction",
        base_position=(0.0, 0.0, 0.0),
    ):
        if end_effector not in spec.URDF_FILES:
            raise ValueError(f"end_effector must be one of {spec.END_EFFECTORS}, got {end_effector!r}")
        self.client = int(client)
        self.step_fn = step_fn
        self.end_effector = end_effector
        self.base_position = np.asarray(base_position, dtype=np.float64).reshape(3)
        urdf = ensure_assets() / spec.URDF_FILES[end_effector]
        self._body = p.loadURDF(
            str(urdf),
            basePosition=self.base_position.tolist(),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=self.client,
        )
        self._tip_link = spec.TIP_LINKS[end_effector]
        self._joints = list(spec.JOINT_INDICES)
        self._gains = [1.0] * len(self._joints)
        self.home_joints = spec.HOME_JOINTS.copy()
        self._ik_kwargs = dict(
            lowerLimits=spec.IK_LOWER_LIMITS.tolist(),
            upperLimits=spec.IK_UPPER_LIMITS.tolist(),
            jointRanges=spec.IK_JOINT_RANGES.tolist(),
            restPoses=spec.IK_REST_POSE.tolist(),
            maxNumIterations=spec.IK_MAX_ITERATIONS,
            residualThreshold=spec.IK_RESIDUAL_THRESHOLD,
            physicsClientId=self.client,
        )
        #: Number of ``step_fn`` calls made by the last :meth:`movej` / :meth:`movep`.
        self.last_move_steps = 0
        self.ee: Suction | Spatula = Suction(self) if end_effector == "suction" else Spatula(self)
        self.reset()

    # ------------------------------------------------------------------ properties
    @property
    def body(self) -> int:
        """pybullet body id of the arm (end effector included)."""
        return self._body

    @property
    def tip_link(self) -> int:
        """pybullet link index of the tool tip (the IK target)."""
        return self._tip_link

    @property
    def joint_indices(self) -> tuple[int, ...]:
        return tuple(self._joints)

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Joints to home with zero velocity, motors holding home, gripper released."""
        self.ee.release()
        for j, q in zip(self._joints, self.home_joints):
            p.resetJointState(self._body, j, float(q), 0.0, physicsClientId=self.client)
        self._hold(self.home_joints)

    def _hold(self, targets) -> None:
        p.setJointMotorControlArray(
            self._body,
            self._joints,
            p.POSITION_CONTROL,
            targetPositions=list(targets),
            positionGains=self._gains,
            physicsClientId=self.client,
        )

    def joint_positions(self) -> np.ndarray:
        """Current angles (rad) of joints 0..5, shape (6,)."""
        states = p.getJointStates(self._body, self._joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def tip_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World pose of the tool tip: (position m (3,), quaternion xyzw (4,))."""
        st = p.getLinkState(self._body, self._tip_link, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(st[4]), np.array(st[5])

    def link_pose(self, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World pose of any link's URDF frame: (position m, quaternion xyzw)."""
        st = p.getLinkState(self._body, link, computeForwardKinematics=True, physicsClientId=self.client)
        return np.array(st[4]), np.array(st[5])

    # ------------------------------------------------------------------ motion
    def solve_ik(self, pose, refine: bool = True, local: bool = True, analytic: bool = True) -> np.ndarray:
        """Joint angles (rad, (6,)) putting the tool tip at ``pose`` (world frame).

        0. With ``analytic`` (default): the closed-form UR5e solution within Ravens' IK
           limits nearest to the current joints (:func:`kinematics.solve_tip_ik`), exact
           and ~15x cheaper than the iterative path below, which is used only when the
           pose is out of reach (it then returns the best effort).

        1. pybullet's IK on the tip link, started from the current joint state, with
           Ravens' null-space limits (``spec.IK_*``), rest pose = home, 100 iterations and
           residual threshold 1e-5. This picks the arm's branch as Ravens does, but its
           null-space bias leaves 2-7 mm of error over much of the workspace.
        2. With ``refine`` (default): damped Newton steps on the exact numpy kinematics
           (:func:`spec.refine_ik`) close that gap on the same branch (never worse than
           step 1, also for unreachable poses).
        3. Joints 3-6 are wrapped to [-pi, pi) as in Ravens.

        Shortcut (``local``, default): when the target is within ``LOCAL_IK_RADIUS`` m and
        ``LOCAL_IK_ANGLE`` rad of the current tip pose (e.g. the 1 mm descent steps), step 1
        is skipped and the Newton steps start from the current joints. A 6-DoF arm has no
        redundancy, so this lands on the same branch as step 1 would, at a fraction of the
        cost; if it does not converge, the full path runs.
        """
        pos, quat = _as_pose(pose)
        quat = quat / np.linalg.norm(quat)
        if analytic:
            q = solve_tip_ik(pos, quat_to_matrix(quat), self.joint_positions(), self.base_position)
            if q is not None:
                return q
        target = None
        if refine:
            target = np.eye(4)
            target[:3, :3] = quat_to_matrix(quat)
            target[:3, 3] = pos
            if local:
                q, pos_err, rot_err = spec.refine_ik(
                    self.joint_positions(), target, self.base_position,
                    return_error=True, start_limit=(LOCAL_IK_RADIUS, LOCAL_IK_ANGLE),
                )  # fmt: skip
                if pos_err < 1e-7 and rot_err < 1e-6:
                    q[2:] = np.mod(q[2:] + np.pi, _TWO_PI) - np.pi
                    return q
        q = p.calculateInverseKinematics(
            self._body,
            self._tip_link,
            targetPosition=pos.tolist(),
            targetOrientation=quat.tolist(),
            **self._ik_kwargs,
        )
        q = np.array(q[: len(self._joints)], dtype=np.float64)
        if refine:
            q = spec.refine_ik(q, target, self.base_position)
        q[2:] = np.mod(q[2:] + np.pi, _TWO_PI) - np.pi
        return q

    def movej(
        self,
        target,
        speed: float = 0.01,
        max_steps: int = 2000,
        hold_target: bool = True,
        until: Callable[[], bool] | None = None,
    ) -> bool:
        """Move the joints towards ``target`` (rad, (6,)) at ``speed`` rad per step.

        Ravens' loop: while some joint error is >= 0.01 rad, command position-control
        targets ``current + unit(error) * speed`` (gains 1) and call ``step_fn()`` once.
        Returns True as soon as every joint error is below 0.01 rad (at once, with zero
        steps, if it already is), False when ``max_steps`` steps were taken without getting
        there (a simulation-step budget). With ``hold_target`` (the default, a deliberate
        addition to Ravens) the motors are then set to hold ``target`` itself rather than
        the last intermediate target, so any later steps settle the arm onto the exact IK
        solution instead of up to 0.01 rad short of it; no step is taken for that.
        ``until`` (optional, not in Ravens) is called after every step; when it returns
        True the motors are set to hold the current joint angles and movej returns True at
        once (e.g. ``until=robot.ee.detect_contact`` stops a descent at first contact
        instead of up to one 0.01 rad chunk later). ``last_move_steps`` records the number
        of steps taken.
        """
        target_arr = np.asarray(target, dtype=np.float64).reshape(len(self._joints))
        if not np.all(np.isfinite(target_arr)):
            raise ValueError(f"movej: non-finite joint target {target_arr.tolist()}")
        # The loop runs once per simulation step: plain floats, no small-array numpy.
        tgt = target_arr.tolist()
        body, joints, client = self._body, self._joints, self.client
        get_states = p.getJointStates
        set_motors = p.setJointMotorControlArray
        control = p.POSITION_CONTROL
        gains = self._gains
        step = self.step_fn
        tol = JOINT_TOLERANCE
        steps = 0
        while True:
            current = [s[0] for s in get_states(body, joints, physicsClientId=client)]
            diff = [t - c for t, c in zip(tgt, current)]
            if max(abs(d) for d in diff) < tol:
                if hold_target:
                    self._hold(tgt)
                self.last_move_steps = steps
                return True
            if steps >= max_steps:
                self.last_move_steps = steps
                return False
            k = speed / math.sqrt(sum(d * d for d in diff))
            set_motors(
                body, joints, control,
                targetPositions=[c + d * k for c, d in zip(current, diff)],
                positionGains=gains, physicsClientId=client,
            )  # fmt: skip
            step()
            steps += 1
            if until is not None and until():
                self._hold([s[0] for s in get_states(body, joints, physicsClientId=client)])
                self.last_move_steps = steps
                return True

    def movep(
        self,
        pose,
        speed: float = 0.01,
        max_steps: int = 2000,
        hold_target: bool = True,
        until: Callable[[], bool] | None = None,
    ) -> bool:
        """Move the tool tip to ``pose`` (world frame): :meth:`solve_ik` then :meth:`movej`."""
        return self.movej(self.solve_ik(pose), speed=speed, max_steps=max_steps, hold_target=hold_target, until=until)


class Suction:
    """Ravens' suction gripper, its cup being the robot's tip link.

    A grasp is a fixed constraint from the tip link to the touched body that freezes
    their relative pose at :meth:`activate` time.
    """

    def __init__(self, robot: UR5e):
        self.robot = robot
        self.client = robot.client
        self.body = robot.body
        self.link = robot.tip_link
        #: True between a contact-making :meth:`activate` and :meth:`release` (Ravens'
        #: flag; it is set even when the touched body was not graspable).
        self.activated = False
        self.constraint: int | None = None
        self._held: int | None = None
        self._held_link = -1

    @property
    def held_body(self) -> int | None:
        """Body id held by the suction constraint, or None."""
        return self._held

    def activate(self, graspable: Collection[int]) -> None:
        """Try to grasp: if the cup touches something and the *last* contact's body is in
        ``graspable``, weld that body (its touched link) to the cup where it is.

        As in Ravens: with no contact nothing happens; otherwise the gripper is marked
        activated whether or not a constraint was made (a fixed body gives no grasp).
        Contacts are those of the last simulation step.
        """
        if self.activated:
            return
        c = self.client
        points = p.getContactPoints(bodyA=self.body, linkIndexA=self.link, physicsClientId=c)
        if not points:
            return
        obj, obj_link = points[-1][2], points[-1][4]
        if obj in graspable and obj != self.body:
            # Constraint frames are relative to the centre-of-mass frames of both sides.
            tip = p.getLinkState(self.body, self.link, computeForwardKinematics=True, physicsClientId=c)
            parent_pose = (tip[0], tip[1])
            if obj_link < 0:
                child_pose = p.getBasePositionAndOrientation(obj, physicsClientId=c)
            else:
                st = p.getLinkState(obj, obj_link, computeForwardKinematics=True, physicsClientId=c)
                child_pose = (st[0], st[1])
            inv_pos, inv_quat = p.invertTransform(parent_pose[0], parent_pose[1])
            rel_pos, rel_quat = p.multiplyTransforms(inv_pos, inv_quat, child_pose[0], child_pose[1])
            self.constraint = p.createConstraint(
                parentBodyUniqueId=self.body,
                parentLinkIndex=self.link,
                childBodyUniqueId=obj,
                childLinkIndex=obj_link,
                jointType=p.JOINT_FIXED,
                jointAxis=(0, 0, 0),
                parentFramePosition=rel_pos,
                parentFrameOrientation=rel_quat,
                childFramePosition=(0, 0, 0),
                childFrameOrientation=(0, 0, 0, 1),
                physicsClientId=c,
            )
            self._held, self._held_link = obj, obj_link
        self.activated = True

    def release(self) -> None:
        """Drop whatever is held (remove the constraint) and deactivate."""
        if self.constraint is not None:
            try:
                p.removeConstraint(self.constraint, physicsClientId=self.client)
            except p.error:  # already gone (e.g. after resetSimulation)
                pass
        self.constraint = None
        self._held, self._held_link = None, -1
        self.activated = False

    def detect_contact(self) -> bool:
        """Nothing held: any contact on the cup. Holding: any contact of the held body (its
        grasped link) with something other than the robot. Contacts of the last step."""
        c = self.client
        if self._held is None:
            return bool(p.getContactPoints(bodyA=self.body, linkIndexA=self.link, physicsClientId=c))
        points = p.getContactPoints(bodyA=self._held, linkIndexA=self._held_link, physicsClientId=c)
        return any(pt[2] != self.body for pt in points)

    def check_grasp(self) -> bool:
        """True when a suction constraint exists."""
        return self.constraint is not None


class Spatula:
    """The spatula: no grasping. ``activate``/``release`` do nothing, ``check_grasp`` is
    False, ``held_body`` None; ``detect_contact`` reports contacts of the blade link."""

    def __init__(self, robot: UR5e):
        self.robot = robot
        self.client = robot.client
        self.body = robot.body
        self.link = robot.tip_link
        self.blade_link = spec.EE_HEAD_LINK
        self.activated = False

    @property
    def held_body(self) -> int | None:
        return None

    def activate(self, graspable: Collection[int]) -> None:
        del graspable

    def release(self) -> None:
        pass

    def detect_contact(self) -> bool:
        return bool(p.getContactPoints(bodyA=self.body, linkIndexA=self.blade_link, physicsClientId=self.client))

    def check_grasp(self) -> bool:
        return False
