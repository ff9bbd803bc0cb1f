"""The UR5e arm: kinematic constants, a numpy forward kinematics and the URDF generator.

Kinematics follow Universal Robots' published standard-DH table for the UR5e (facts
Appendix A), with the robot base at the world origin, +z up, metres and radians. Frames:

* ``F0`` is the base frame; DH frame ``F_i`` (i = 1..6) sits after joint ``i``;
  ``F6`` is the flange, named **tool0** (its +z axis points out of the flange).
* The **tool tip** frame is ``TOOL_TIP_OFFSET`` = 0.12 m beyond tool0 along tool0's +z
  (as in Ravens) and rotated by ``R_TIP_IN_TOOL0`` so that *the tip's orientation is the
  identity quaternion exactly when the tool points straight down* (tool0 +z = world -z).
  The tool then extends along the tip frame's +z (upwards, towards the flange), and a yaw
  of the tip pose rotates the tool about world z.
* URDF link ``i`` (i = 1..6) carries frame ``L_i = F_{i-1} @ Rz(q_i)`` so that every
  revolute joint turns about its link's z axis.

pybullet indices (both variants, loaded with ``useFixedBase=True``): joints/links
``0..5`` are the six revolute joints (shoulder pan, shoulder lift, elbow, wrist 1-3),
``6`` tool0 (fixed), ``7`` the end effector's visual-only base, ``8`` the suction head
(collision cylinder, 10 mm diameter) or the spatula blade, ``9`` the tool tip
(``TIP_LINK``). The suction tip link carries the suction cup's collision cylinder with its
bottom face exactly at the tip frame.

Spatula: the blade is a box 0.05 x 0.005 x 0.11 m (Ravens' ``ravens/tasks/grippers.py``) with friction 1.0. In the
tip frame its 11 cm side runs along z (from the tip up towards the flange), its 5 cm width
along **y** and its 5 mm thickness along **x**; the tip frame is at the centre of the
blade's bottom edge. So at yaw 0 the blade's broad face looks along world +x, and a push
moves along the pose's +x axis (Ravens' push yaw is atan2(dy, dx) of the push direction).

Importing this module needs numpy only (no pybullet).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import meshes
from .urdf import (
    Box,
    Collision,
    Cylinder,
    Inertial,
    Joint,
    Link,
    Material,
    Mesh,
    Robot,
    Visual,
    matrix_to_rpy,
    rotation_z_to,
)

PI = math.pi

# --------------------------------------------------------------------------------------
# Kinematic and dynamic constants (facts Appendix A)
# --------------------------------------------------------------------------------------

#: Standard DH parameters of the UR5e, metres / radians (theta offsets are all zero).
DH_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
DH_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
DH_ALPHA = np.array([PI / 2, 0.0, 0.0, PI / 2, -PI / 2, 0.0])
#: Link masses (kg) and centres of mass (m, in DH frame F_i of link i).
LINK_MASSES = np.array([3.761, 8.058, 2.846, 1.37, 1.3, 0.365])
LINK_COMS = np.array(
    [
        [0.0, -0.02561, 0.00193],
        [0.2125, 0.0, 0.11336],
        [0.15, 0.0, 0.0265],
        [0.0, -0.0018, 0.01634],
        [0.0, 0.0018, 0.01634],
        [0.0, 0.0, -0.001159],
    ]
)

#: Distance from tool0 (flange) to the tool tip along tool0's +z, metres (as in Ravens).
TOOL_TIP_OFFSET = 0.12
#: Rotation of the tip frame in tool0's frame. Chosen so that at ``CANONICAL_JOINTS``
#: (Ravens' home angles) the tip orientation is exactly the identity.
R_TIP_IN_TOOL0 = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: Tool tip pose in tool0's frame (4x4).
T_TIP_IN_TOOL0 = np.eye(4)
T_TIP_IN_TOOL0[:3, :3] = R_TIP_IN_TOOL0
T_TIP_IN_TOOL0[2, 3] = TOOL_TIP_OFFSET

# --------------------------------------------------------------------------------------
# pybullet indices and names
# --------------------------------------------------------------------------------------

JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
ARM_LINK_NAMES = (
    "base_link",
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
#: pybullet joint indices of the six revolute joints.
JOINT_INDICES = (0, 1, 2, 3, 4, 5)
#: pybullet link index of tool0 (the flange, DH frame F6).
TOOL0_LINK = 6
#: pybullet link index of the end effector's visual-only base on the flange.
EE_BASE_LINK = 7
#: pybullet link index of the suction head (collision cylinder) / the spatula blade.
EE_HEAD_LINK = 8
#: pybullet link index of the tool tip (IK target), same in both variants.
TIP_LINK = 9
TIP_LINKS = {"suction": TIP_LINK, "spatula": TIP_LINK}
#: Link names of the end-effector links 6..9 per variant.
EE_LINK_NAMES = {
    "suction": ("tool0", "suction_base", "suction_head", "suction_tip"),
    "spatula": ("tool0", "spatula_base", "spatula_blade", "spatula_tip"),
}
#: URDF files relative to the asset root.
URDF_FILES = {"suction": "ur5e/ur5e_suction.urdf", "spatula": "ur5e/ur5e_spatula.urdf"}
END_EFFECTORS = tuple(URDF_FILES)

# --------------------------------------------------------------------------------------
# Joint configurations and limits (radians)
# --------------------------------------------------------------------------------------

#: Ravens' home angles [-1, -0.5, 0.5, -0.5, -0.5, 0] * pi: on the UR5e they put the tip,
#: pointing down with identity orientation, at (0.4919, 0.1333, 0.3679) m.
CANONICAL_JOINTS = np.array([-1.0, -0.5, 0.5, -0.5, -0.5, 0.0]) * PI
#: Home configuration: tool straight down (tip quaternion = identity), tip at
#: ``HOME_TIP_POSITION`` (like Ravens' home tip, (0.487, 0.109, 0.312)). The upper arm
#: stands vertical over the base; over the workspace footprint (x >= 0.25 m) the lowest
#: point of the arm is the suction cup at z = 0.31 m, so the arm is out of the heightmap
#: (z < 0.28 m). Solved near ``CANONICAL_JOINTS`` with this module's kinematics.
HOME_JOINTS = np.array(
    [
        -3.189418595268749,
        -1.5788524070670713,
        1.7269871860280397,
        -1.7189311057558647,
        -1.5707963267948968,
        -0.047825941678955736,
    ]
)
#: Tool-tip position at ``HOME_JOINTS`` (m, world frame, base at the origin).
HOME_TIP_POSITION = np.array([0.49, 0.11, 0.31])

#: URDF joint limits (pybullet enforces these): +-2 pi, elbow +-pi.
JOINT_LOWER = np.array([-2 * PI, -2 * PI, -PI, -2 * PI, -2 * PI, -2 * PI])
JOINT_UPPER = -JOINT_LOWER
#: Joint torque limits (N m) and speed limits (rad/s) of the UR5e, written to the URDF.
JOINT_EFFORT = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
JOINT_VELOCITY = np.full(6, PI)

#: IK null-space limits in the spirit of Ravens (``solve_ik`` in ``ravens/environments/environment.py``; the UR5e shares the UR5's DH
#: sign conventions, so the same numbers apply): base pan within +-90 deg of facing +x,
#: shoulder lift between horizontal-forward (0) and 45 deg past vertical, others free.
IK_LOWER_LIMITS = np.array([-3 * PI / 2, -2.3562, -17.0, -17.0, -17.0, -17.0])
IK_UPPER_LIMITS = np.array([-PI / 2, 0.0, 17.0, 17.0, 17.0, 17.0])
IK_JOINT_RANGES = np.array([PI, 2.3562, 34.0, 34.0, 34.0, 34.0])
IK_REST_POSE = HOME_JOINTS.copy()
IK_MAX_ITERATIONS = 100
IK_RESIDUAL_THRESHOLD = 1e-5

# --------------------------------------------------------------------------------------
# Forward kinematics (numpy)
# --------------------------------------------------------------------------------------


def _dh_matrices(q: np.ndarray) -> np.ndarray:
    """(..., 6) joint angles -> (..., 6, 4, 4) DH transforms F_{i-1} -> F_i."""
    ct, st = np.cos(q), np.sin(q)
    ca, sa = np.cos(DH_ALPHA), np.sin(DH_ALPHA)
    m = np.zeros(q.shape + (4, 4))
    m[..., 0, 0] = ct
    m[..., 0, 1] = -st * ca
    m[..., 0, 2] = st * sa
    m[..., 0, 3] = DH_A * ct
    m[..., 1, 0] = st
    m[..., 1, 1] = ct * ca
    m[..., 1, 2] = -ct * sa
    m[..., 1, 3] = DH_A * st
    m[..., 2, 1] = sa
    m[..., 2, 2] = ca
    m[..., 2, 3] = DH_D
    m[..., 3, 3] = 1.0
    return m


def dh_frames(joints, base_position=(0.0, 0.0, 0.0)) -> np.ndarray:
    """World poses (4x4) of DH frames F0..F6 for joint angles (..., 6): shape (..., 7, 4, 4).

    F0 is the base frame at ``base_position`` (world-axis aligned), F6 is tool0.
    """
    q = np.asarray(joints, dtype=np.float64)
    if q.shape[-1] != 6:
        raise ValueError(f"expected 6 joint angles, got shape {q.shape}")
    a = _dh_matrices(q)
    out = np.empty(q.shape[:-1] + (7, 4, 4))
    t = np.broadcast_to(np.eye(4), q.shape[:-1] + (4, 4)).copy()
    t[..., :3, 3] = np.asarray(base_position, dtype=np.float64)
    out[..., 0, :, :] = t
    for i in range(6):
        t = t @ a[..., i, :, :]
        out[..., i + 1, :, :] = t
    return out


def forward_kinematics(joints, link: str = "tip", base_position=(0.0, 0.0, 0.0)) -> np.ndarray:
    """World pose (4x4, metres) of the tool tip (``link="tip"``) or tool0 (``"tool0"``).

    ``joints`` are the six joint angles in radians (pybullet joints 0..5), or a batch
    (..., 6) giving (..., 4, 4). The base sits at ``base_position`` with world axes.
    """
    f6 = dh_frames(joints, base_position)[..., 6, :, :]
    if link == "tool0":
        return f6
    if link == "tip":
        return f6 @ T_TIP_IN_TOOL0
    raise ValueError(f"forward_kinematics: link must be 'tip' or 'tool0', got {link!r}")


_CA = [math.cos(a) for a in DH_ALPHA]  # scalar copies for the fast path
_SA = [math.sin(a) for a in DH_ALPHA]
_A = [float(a) for a in DH_A]
_D = [float(d) for d in DH_D]


def tip_jacobian(joints, base_position=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Geometric Jacobian (6x6: linear m/rad rows 0-2, angular rows 3-5, world frame) of
    the tool tip at ``joints`` (6,), and the tip pose (4x4). Single configuration only:
    a scalar-float path (no small-array numpy overhead) used inside IK refinement."""
    # Frame F_{i} as a rotation (row-major r00..r22) and origin, in plain floats.
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    ox, oy, oz = (float(v) for v in base_position)
    axes, origins = [], []
    for i, qi in enumerate(np.asarray(joints, dtype=np.float64).tolist()):
        axes.append((r02, r12, r22))
        origins.append((ox, oy, oz))
        ct, st = math.cos(qi), math.sin(qi)
        ca, sa, a, d = _CA[i], _SA[i], _A[i], _D[i]
        # Translation (a ct, a st, d) in the current frame.
        tx, ty = a * ct, a * st
        ox, oy, oz = (
            ox + r00 * tx + r01 * ty + r02 * d,
            oy + r10 * tx + r11 * ty + r12 * d,
            oz + r20 * tx + r21 * ty + r22 * d,
        )
        # R <- R @ [[ct, -st ca, st sa], [st, ct ca, -ct sa], [0, sa, ca]]
        m00, m01, m02, m10, m11, m12, m21, m22 = ct, -st * ca, st * sa, st, ct * ca, -ct * sa, sa, ca
        r00, r01, r02 = r00 * m00 + r01 * m10, r00 * m01 + r01 * m11 + r02 * m21, r00 * m02 + r01 * m12 + r02 * m22
        r10, r11, r12 = r10 * m00 + r11 * m10, r10 * m01 + r11 * m11 + r12 * m21, r10 * m02 + r11 * m12 + r12 * m22
        r20, r21, r22 = r20 * m00 + r21 * m10, r20 * m01 + r21 * m11 + r22 * m21, r20 * m02 + r21 * m12 + r22 * m22
    tool0 = np.array(
        [[r00, r01, r02, ox], [r10, r11, r12, oy], [r20, r21, r22, oz], [0.0, 0.0, 0.0, 1.0]]
    )
    tip = tool0 @ T_TIP_IN_TOOL0
    px, py, pz = tip[0, 3], tip[1, 3], tip[2, 3]
    rows = [[], [], [], [], [], []]
    for (zx, zy, zz), (qx, qy, qz) in zip(axes, origins):
        dx, dy, dz = px - qx, py - qy, pz - qz
        rows[0].append(zy * dz - zz * dy)
        rows[1].append(zz * dx - zx * dz)
        rows[2].append(zx * dy - zy * dx)
        rows[3].append(zx)
        rows[4].append(zy)
        rows[5].append(zz)
    return np.array(rows), tip


def _rotation_error(r_target: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Axis-angle vector (rad, world frame) of the rotation taking ``r`` onto ``r_target``."""
    m = r_target @ r.T
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m.tolist()
    cos = min(1.0, max(-1.0, (m00 + m11 + m22 - 1.0) / 2.0))
    vx, vy, vz = 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    angle = math.atan2(s, cos)
    if s < 1e-12:
        if cos > 0:
            return np.zeros(3)
        # Half turn: the axis is the eigenvector of m with eigenvalue 1.
        w, vecs = np.linalg.eigh((m + m.T) / 2)
        return vecs[:, int(np.argmax(w))] * math.pi
    k = angle / s
    return np.array([vx * k, vy * k, vz * k])


#: Weight (m per rad) of orientation error against position error when ranking IK results.
IK_ORIENTATION_WEIGHT = 0.1
_IK_ROW_WEIGHTS = np.array([1.0, 1.0, 1.0, IK_ORIENTATION_WEIGHT, IK_ORIENTATION_WEIGHT, IK_ORIENTATION_WEIGHT])


def pose_error(joints, target: np.ndarray, base_position=(0.0, 0.0, 0.0)) -> tuple[float, float]:
    """(position error m, orientation error rad) of the tip at ``joints`` vs a 4x4 target."""
    t = tip_jacobian(joints, base_position)[1]  # the fast scalar forward kinematics
    return float(np.linalg.norm(target[:3, 3] - t[:3, 3])), float(
        np.linalg.norm(_rotation_error(target[:3, :3], t[:3, :3]))
    )


def refine_ik(
    joints,
    target: np.ndarray,
    base_position=(0.0, 0.0, 0.0),
    iterations: int = 30,
    return_error: bool = False,
    start_limit: tuple[float, float] | None = None,
):
    """Polish an IK solution with damped Newton steps on this module's exact kinematics.

    ``joints`` (6,) is the start (e.g. pybullet's answer), ``target`` the 4x4 world pose of
    the tip. Returns the best configuration seen (by position error plus
    ``IK_ORIENTATION_WEIGHT`` x orientation error): for a reachable target that is exact to
    ~1e-9 m, for an unreachable one never worse than the start. Steps are capped at 0.2
    rad per joint, so the result stays on the start's branch. With ``return_error`` the
    result is ``(joints, position error m, orientation error rad)``. With ``start_limit``
    ``(m, rad)``, a start further than that from the target is returned unchanged.
    """
    q = np.asarray(joints, dtype=np.float64).copy()
    w = IK_ORIENTATION_WEIGHT
    best_q, best_cost, best_err = q.copy(), math.inf, (math.inf, math.inf)
    lam2 = 1e-6
    for it in range(iterations + 1):
        jac, tip = tip_jacobian(q, base_position)
        e = np.empty(6)
        e[:3] = target[:3, 3] - tip[:3, 3]
        e[3:] = _rotation_error(target[:3, :3], tip[:3, :3])
        ex, ey, ez, ea, eb, ec = e.tolist()
        ep, eo = math.sqrt(ex * ex + ey * ey + ez * ez), math.sqrt(ea * ea + eb * eb + ec * ec)
        if it == 0 and start_limit is not None and (ep >= start_limit[0] or eo >= start_limit[1]):
            best_q, best_err = q.copy(), (ep, eo)
            break
        cost = ep + w * eo
        if cost < best_cost:
            best_q, best_cost, best_err = q.copy(), cost, (ep, eo)
        if ep < 1e-9 and eo < 1e-8:
            break
        # Weighted damped least squares: rows scaled so 1 rad counts as w metres.
        wj = jac * _IK_ROW_WEIGHTS[:, None]
        a = wj.T @ wj
        a.flat[::7] += lam2
        dq = np.linalg.solve(a, wj.T @ (e * _IK_ROW_WEIGHTS))
        big = float(np.abs(dq).max())
        if big > 0.2:
            dq *= 0.2 / big
        q = q + dq
    if return_error:
        return best_q, best_err[0], best_err[1]
    return best_q


def tip_down_reach(z: float) -> float:
    """Largest horizontal distance (m) from the base axis at which the tool tip can be put
    at height ``z`` (m, base frame) pointing straight down: the elbow is then straight.

    About 0.924 m at z = 0.01, 0.912 m at z = 0.1 and 0.835 m at z = 0.32, so the
    workspace corners (0.75, +-0.5) (0.901 m) are reachable on the table but not at
    Ravens' approach height 0.32 m.
    """
    dz = z + TOOL_TIP_OFFSET + DH_D[5] - DH_D[0]  # wrist-1 centre above the shoulder axis
    reach = -(DH_A[1] + DH_A[2])
    if abs(dz) >= reach:
        return 0.0
    radial = math.sqrt(reach * reach - dz * dz) + DH_D[4]
    return math.sqrt(radial * radial + DH_D[3] * DH_D[3])


def tip_down_reachable(position, base_position=(0.0, 0.0, 0.0)) -> bool:
    """Can the tool tip reach ``position`` (world, m) pointing straight down (any yaw)?"""
    d = np.asarray(position, dtype=np.float64) - np.asarray(base_position, dtype=np.float64)
    h = math.hypot(d[0], d[1])
    return DH_D[3] < h <= tip_down_reach(float(d[2]))


def link_frames(joints, base_position=(0.0, 0.0, 0.0)) -> np.ndarray:
    """World poses (..., 7, 4, 4) of the URDF frames of base_link and links 0..5.

    Index 0 is base_link, index ``j + 1`` is pybullet link ``j`` (frame F_j @ Rz(q_j+1)).
    """
    q = np.asarray(joints, dtype=np.float64)
    f = dh_frames(q, base_position)
    out = f.copy()
    c, s = np.cos(q), np.sin(q)
    rz = np.zeros(q.shape + (4, 4))
    rz[..., 0, 0], rz[..., 0, 1], rz[..., 1, 0], rz[..., 1, 1] = c, -s, s, c
    rz[..., 2, 2] = rz[..., 3, 3] = 1.0
    for i in range(6):
        out[..., i + 1, :, :] = f[..., i, :, :] @ rz[..., i, :, :]
    return out


# --------------------------------------------------------------------------------------
# URDF generation
# --------------------------------------------------------------------------------------

UR_GREY = Material("ur_grey", (0.80, 0.81, 0.83, 1.0))
UR_JOINT = Material("ur_joint", (0.66, 0.68, 0.71, 1.0))
UR_BLUE = Material("ur_blue", (0.27, 0.55, 0.85, 1.0))
UR_DARK = Material("ur_dark", (0.18, 0.18, 0.20, 1.0))
TIP_BLUE = Material("suction_tip_blue", (0.12, 0.35, 0.85, 1.0))
SPATULA_GREY = Material("spatula_grey", (0.55, 0.56, 0.58, 1.0))

#: Spatula blade size in the tip frame (x thickness, y width, z height), metres.
SPATULA_BLADE_SIZE = (0.005, 0.05, 0.11)
SPATULA_FRICTION = 1.0
#: Suction head (10 mm diameter) and cup dimensions, metres, along tool0 +z from tool0.
SUCTION_HEAD_RADIUS = 0.005
SUCTION_HEAD_SPAN = (0.08, 0.106)
SUCTION_TIP_RADIUS = 0.01
SUCTION_TIP_SPAN = (0.1055, TOOL_TIP_OFFSET)

# Arm geometry: (link index 0..6, start, end, radius, material, collide) in world
# coordinates at the zero configuration, where F0..F6 are axis aligned (link 0 is
# base_link). Lateral offsets along the joint axes mimic the real arm (upper arm at
# 0.138 m, forearm near 0, wrist at d4 = 0.1333 m).
_Z1 = DH_D[0]
_X2, _X3 = DH_A[1], DH_A[1] + DH_A[2]
_Y4, _Z5, _Y6 = -DH_D[3], DH_D[0] - DH_D[4], -DH_D[3] - DH_D[5]
_ARM_PIECES = [
    (0, (0, 0, 0.0), (0, 0, 0.082), 0.075, UR_JOINT, True),
    (0, (0, 0, 0.082), (0, 0, 0.088), 0.068, UR_BLUE, False),
    (1, (0, 0, 0.088), (0, 0, _Z1), 0.0625, UR_JOINT, True),
    (1, (0, 0.07, _Z1), (0, -0.075, _Z1), 0.0625, UR_JOINT, True),
    (1, (0, 0.07, _Z1), (0, 0.075, _Z1), 0.056, UR_BLUE, False),
    (2, (0, -0.075, _Z1), (0, -0.19, _Z1), 0.0625, UR_JOINT, True),
    (2, (0, -0.19, _Z1), (0, -0.195, _Z1), 0.056, UR_BLUE, False),
    (2, (-0.03, -0.138, _Z1), (_X2 + 0.03, -0.138, _Z1), 0.046, UR_GREY, True),
    (2, (_X2, -0.085, _Z1), (_X2, -0.19, _Z1), 0.05, UR_JOINT, True),
    (2, (_X2, -0.19, _Z1), (_X2, -0.195, _Z1), 0.044, UR_BLUE, False),
    (3, (_X2, -0.085, _Z1), (_X2, 0.03, _Z1), 0.05, UR_JOINT, True),
    (3, (_X2, 0.03, _Z1), (_X2, 0.035, _Z1), 0.044, UR_BLUE, False),
    (3, (_X2 - 0.03, -0.02, _Z1), (_X3 + 0.03, -0.02, _Z1), 0.037, UR_GREY, True),
    (3, (_X3, 0.03, _Z1), (_X3, -0.065, _Z1), 0.045, UR_JOINT, True),
    (3, (_X3, 0.03, _Z1), (_X3, 0.035, _Z1), 0.04, UR_BLUE, False),
    (4, (_X3, -0.065, _Z1), (_X3, _Y4 - 0.045, _Z1), 0.045, UR_JOINT, True),
    (4, (_X3, _Y4 - 0.045, _Z1), (_X3, _Y4 - 0.05, _Z1), 0.04, UR_BLUE, False),
    (5, (_X3, _Y4, _Z1 - 0.045), (_X3, _Y4, _Z5), 0.045, UR_JOINT, True),
    (5, (_X3, _Y4 + 0.04, _Z5), (_X3, _Y4 - 0.045, _Z5), 0.045, UR_JOINT, True),
    (5, (_X3, _Y4 + 0.04, _Z5), (_X3, _Y4 + 0.045, _Z5), 0.04, UR_BLUE, False),
    (6, (_X3, _Y4 - 0.045, _Z5), (_X3, _Y6 + 0.01, _Z5), 0.045, UR_JOINT, True),
    (6, (_X3, _Y6 + 0.01, _Z5), (_X3, _Y6, _Z5), 0.0315, UR_DARK, True),
]

# Principal axis of each link's body in its own DH frame F_i, radius and length, used for
# an approximate (solid-cylinder) inertia tensor about the published centre of mass.
_LINK_INERTIA_SHAPES = [
    ((0, 1, 0), 0.06, 0.15),
    ((1, 0, 0), 0.05, 0.50),
    ((1, 0, 0), 0.04, 0.45),
    ((0, 1, 0), 0.045, 0.11),
    ((0, 1, 0), 0.045, 0.10),
    ((0, 0, 1), 0.045, 0.05),
]

#: Sides of the arm's cylinder visuals: 16 (TinyRenderer draws the arm in every camera image;
#: 32 sides made a three-camera render 0.19 s instead of 0.14 s, with no visible gain at 640x480).
_SEGMENTS = 16


def _dh_step(i: int) -> np.ndarray:
    """Fixed part Tz(d_i) Tx(a_i) Rx(alpha_i) of DH step i (0-based): F_i in L_{i+1}."""
    ca, sa = math.cos(DH_ALPHA[i]), math.sin(DH_ALPHA[i])
    return np.array([[1, 0, 0, DH_A[i]], [0, ca, -sa, 0], [0, sa, ca, DH_D[i]], [0, 0, 0, 1.0]])


def _segment_pose(p0, p1) -> tuple[np.ndarray, float]:
    """4x4 pose whose z axis runs from p0 to p1, centred between them; and the length."""
    p0, p1 = np.asarray(p0, dtype=np.float64), np.asarray(p1, dtype=np.float64)
    d = p1 - p0
    m = np.eye(4)
    m[:3, :3] = rotation_z_to(d)
    m[:3, 3] = (p0 + p1) / 2
    return m, float(np.linalg.norm(d))


def _inertia_cylinder_along(mass, axis_in_frame, radius, length, com, frame_in_link) -> Inertial:
    r = frame_in_link[:3, :3] @ rotation_z_to(axis_in_frame)
    com_link = frame_in_link[:3, :3] @ np.asarray(com) + frame_in_link[:3, 3]
    return Inertial.cylinder(mass, radius, length, xyz=tuple(com_link), rpy=matrix_to_rpy(r))


def _tiny_inertial(mass: float = 0.01) -> Inertial:
    return Inertial.box(mass, (0.01, 0.01, 0.01))


class _MeshSink:
    """Collects mesh pieces per (link, material) and writes one OBJ per group."""

    def __init__(self, mesh_dir: Path, prefix: str):
        self.mesh_dir, self.prefix = mesh_dir, prefix
        self.groups: dict[tuple[str, str], tuple[Material, list]] = {}

    def add(self, link: str, material: Material, mesh) -> None:
        self.groups.setdefault((link, material.name), (material, []))[1].append(mesh)

    def visuals(self, link: str) -> list[Visual]:
        out = []
        for (lk, mat_name), (mat, pieces) in self.groups.items():
            if lk != link:
                continue
            fname = f"{self.prefix}{link}_{mat_name}.obj"
            v, f = meshes.merge(*pieces)
            meshes.write_obj(self.mesh_dir / fname, v, f, name=f"{link}_{mat_name}")
            out.append(Visual(Mesh(f"meshes/{fname}"), material=mat))
        return out


def _arm_robot(name: str, mesh_dir: Path) -> tuple[Robot, np.ndarray]:
    """The arm (base_link + 6 revolute links + tool0). Returns the robot and L_i(0) poses."""
    robot = Robot(name)
    zero_frames = dh_frames(np.zeros(6))  # F0..F6 at q = 0; L_i(0) = F_{i-1}(0)
    sink = _MeshSink(mesh_dir, "")
    collisions: dict[int, list[Collision]] = {i: [] for i in range(7)}
    for li, p0, p1, radius, mat, collide in _ARM_PIECES:
        link_pose = zero_frames[max(li - 1, 0)] if li > 0 else np.eye(4)
        seg, length = _segment_pose(p0, p1)
        local = np.linalg.inv(link_pose) @ seg
        sink.add(ARM_LINK_NAMES[li], mat, meshes.transform(meshes.cylinder(radius, length, _SEGMENTS), local))
        if collide:
            collisions[li].append(
                Collision(Cylinder(radius, length), xyz=tuple(local[:3, 3]), rpy=matrix_to_rpy(local[:3, :3]))
            )
    for li, lname in enumerate(ARM_LINK_NAMES):
        if li == 0:
            inertial = Inertial.cylinder(4.0, 0.075, 0.086, xyz=(0.0, 0.0, 0.043))
        else:
            axis, r, length = _LINK_INERTIA_SHAPES[li - 1]
            inertial = _inertia_cylinder_along(
                float(LINK_MASSES[li - 1]), axis, r, length, LINK_COMS[li - 1], _dh_step(li - 1)
            )
        robot.add_link(Link(lname, visuals=sink.visuals(lname), collisions=collisions[li], inertial=inertial))
    for i, jname in enumerate(JOINT_NAMES):
        origin = np.eye(4) if i == 0 else _dh_step(i - 1)
        robot.add_joint(
            Joint(
                jname, "revolute", ARM_LINK_NAMES[i], ARM_LINK_NAMES[i + 1],
                xyz=tuple(origin[:3, 3]), rpy=matrix_to_rpy(origin[:3, :3]), axis=(0, 0, 1),
                lower=float(JOINT_LOWER[i]), upper=float(JOINT_UPPER[i]),
                effort=float(JOINT_EFFORT[i]), velocity=float(JOINT_VELOCITY[i]),
            )
        )  # fmt: skip
    flange = _dh_step(5)
    robot.add_link(Link("tool0", inertial=_tiny_inertial()))
    robot.add_joint(
        Joint("wrist_3_link-tool0_fixed_joint", "fixed", "wrist_3_link", "tool0",
              xyz=tuple(flange[:3, 3]), rpy=matrix_to_rpy(flange[:3, :3]))
    )  # fmt: skip
    return robot, zero_frames


def _tool_mesh(z0: float, z1: float, radius: float, radius_top: float | None = None):
    """A cylinder (or frustum) along tool0 +z from z0 to z1, in tool0 coordinates."""
    m = np.eye(4)
    m[2, 3] = (z0 + z1) / 2
    return meshes.transform(meshes.cylinder(radius, z1 - z0, _SEGMENTS, radius_top=radius_top), m)


def _ee_base_visuals(sink: _MeshSink, link: str, short: bool) -> None:
    """The visual-only mount on the flange (tool0 coordinates, z out of the flange)."""
    sink.add(link, UR_DARK, _tool_mesh(0.0, 0.012, 0.032))
    if short:
        sink.add(link, UR_GREY, _tool_mesh(0.012, 0.02, 0.028, 0.02))
        return
    sink.add(link, UR_GREY, _tool_mesh(0.012, 0.05, 0.022))
    sink.add(link, UR_GREY, _tool_mesh(0.05, 0.065, 0.022, 0.009))
    sink.add(link, UR_DARK, _tool_mesh(0.065, 0.08, 0.008))


def _tip_joint(parent: str, child: str) -> Joint:
    return Joint(
        f"{parent}-{child}_fixed_joint", "fixed", parent, child,
        xyz=(0.0, 0.0, TOOL_TIP_OFFSET), rpy=matrix_to_rpy(R_TIP_IN_TOOL0),
    )  # fmt: skip


def _suction_robot(mesh_dir: Path) -> Robot:
    robot, _ = _arm_robot("ur5e_suction", mesh_dir)
    names = EE_LINK_NAMES["suction"]
    sink = _MeshSink(mesh_dir, "")
    _ee_base_visuals(sink, names[1], short=False)
    base_inertial = Inertial.cylinder(0.1, 0.022, 0.08, xyz=(0, 0, 0.04))
    robot.add_link(Link(names[1], visuals=sink.visuals(names[1]), inertial=base_inertial))
    robot.add_joint(Joint(f"tool0-{names[1]}_fixed_joint", "fixed", "tool0", names[1]))
    z0, z1 = SUCTION_HEAD_SPAN
    head_c = (0.0, 0.0, (z0 + z1) / 2)
    robot.add_link(
        Link(
            names[2],
            visuals=[Visual(Cylinder(SUCTION_HEAD_RADIUS, z1 - z0), xyz=head_c, material=UR_GREY)],
            collisions=[Collision(Cylinder(SUCTION_HEAD_RADIUS, z1 - z0), xyz=head_c)],
            inertial=Inertial.cylinder(0.02, SUCTION_HEAD_RADIUS, z1 - z0, xyz=head_c),
        )
    )
    robot.add_joint(Joint(f"{names[1]}-{names[2]}_fixed_joint", "fixed", names[1], names[2]))
    # The cup, in the tip frame: its axis along tip z, bottom face at the tip origin.
    t0, t1 = SUCTION_TIP_SPAN
    cup_len = t1 - t0
    cup_c = (0.0, 0.0, cup_len / 2)
    robot.add_link(
        Link(
            names[3],
            visuals=[Visual(Cylinder(SUCTION_TIP_RADIUS, cup_len), xyz=cup_c, material=TIP_BLUE)],
            collisions=[Collision(Cylinder(SUCTION_TIP_RADIUS, cup_len), xyz=cup_c)],
            # Inertial frame = link frame, so pybullet's IK/constraints see the tip itself.
            inertial=_tiny_inertial(),
        )
    )
    robot.add_joint(_tip_joint(names[2], names[3]))
    return robot


def _spatula_robot(mesh_dir: Path) -> Robot:
    robot, _ = _arm_robot("ur5e_spatula", mesh_dir)
    names = EE_LINK_NAMES["spatula"]
    sink = _MeshSink(mesh_dir, "")
    _ee_base_visuals(sink, names[1], short=True)
    base_inertial = Inertial.cylinder(0.05, 0.03, 0.02, xyz=(0, 0, 0.01))
    robot.add_link(Link(names[1], visuals=sink.visuals(names[1]), inertial=base_inertial))
    robot.add_joint(Joint(f"tool0-{names[1]}_fixed_joint", "fixed", "tool0", names[1]))
    # Blade, written in the blade link's frame (= tool0's): its centre is 0.055 m above
    # the tip along the tip's z, its axes those of the tip frame.
    size = SPATULA_BLADE_SIZE
    centre = T_TIP_IN_TOOL0 @ np.array([0.0, 0.0, size[2] / 2, 1.0])
    rpy = matrix_to_rpy(R_TIP_IN_TOOL0)
    xyz = tuple(centre[:3])
    robot.add_link(
        Link(
            names[2],
            visuals=[Visual(Box(size), xyz=xyz, rpy=rpy, material=SPATULA_GREY)],
            collisions=[Collision(Box(size), xyz=xyz, rpy=rpy)],
            inertial=Inertial.box(0.1, size, xyz=xyz, rpy=rpy),
            contact={"lateral_friction": SPATULA_FRICTION},
        )
    )
    robot.add_joint(Joint(f"{names[1]}-{names[2]}_fixed_joint", "fixed", names[1], names[2]))
    robot.add_link(Link(names[3], inertial=_tiny_inertial()))
    robot.add_joint(_tip_joint(names[2], names[3]))
    return robot


def generate(root: Path) -> list[Path]:
    """Write ``ur5e/ur5e_suction.urdf``, ``ur5e/ur5e_spatula.urdf`` and their meshes under
    ``root``. Returns the written URDF paths."""
    root = Path(root)
    mesh_dir = root / "ur5e" / "meshes"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    out = []
    for variant, build in (("suction", _suction_robot), ("spatula", _spatula_robot)):
        out.append(build(mesh_dir).write(root / URDF_FILES[variant]))
    return out
