"""Pure geometry: pixel <-> world, quaternions and rigid poses. No simulator, no torch.

Conventions: positions in metres in the world frame; quaternions (x, y, z, w); Euler angles
(roll, pitch, yaw) in radians with pybullet's convention R = Rz(yaw) @ Ry(pitch) @ Rx(roll);
heightmap pixels as (row, col) with row along +y and col along +x.
"""

from __future__ import annotations

import math

import numpy as np

from .schema import BOUNDS, HEIGHTMAP_SHAPE, PIXEL_SIZE

# --------------------------------------------------------------------------------------
# Pixel <-> world
# --------------------------------------------------------------------------------------


def pix_to_xyz(pixel, height: np.ndarray | float, bounds=BOUNDS, pixel_size: float = PIXEL_SIZE) -> np.ndarray:
    """Heightmap pixel (row, col) -> world point (x, y, z), metres.

    ``height`` is either the whole height map (metres; z is read at the pixel) or a scalar
    height. Pixel (0, 0) maps to the workspace corner (x_min, y_min), no half-pixel offset
    (the original Ravens convention).
    """
    row, col = int(pixel[0]), int(pixel[1])
    x = bounds[0, 0] + col * pixel_size
    y = bounds[1, 0] + row * pixel_size
    if np.ndim(height) == 0:
        z = bounds[2, 0] + float(height)
    else:
        z = bounds[2, 0] + float(height[row, col])
    return np.array([x, y, z], dtype=np.float64)


def xyz_to_pix(position, bounds=BOUNDS, pixel_size: float = PIXEL_SIZE, clip: bool = True,
               shape=HEIGHTMAP_SHAPE) -> tuple[int, int]:
    """World point (x, y[, z]) -> heightmap pixel (row, col), by rounding.

    With ``clip`` the pixel is clipped into the ``shape = (rows, cols)`` heightmap.
    """
    col = int(np.round((position[0] - bounds[0, 0]) / pixel_size))
    row = int(np.round((position[1] - bounds[1, 0]) / pixel_size))
    if clip:
        row = int(np.clip(row, 0, shape[0] - 1))
        col = int(np.clip(col, 0, shape[1] - 1))
    return row, col


def pix_centres_xy(bounds=BOUNDS, pixel_size: float = PIXEL_SIZE, shape=HEIGHTMAP_SHAPE) -> tuple[np.ndarray, np.ndarray]:
    """World x (cols) and y (rows) of every pixel under ``pix_to_xyz``: two 1-D arrays."""
    xs = bounds[0, 0] + np.arange(shape[1]) * pixel_size
    ys = bounds[1, 0] + np.arange(shape[0]) * pixel_size
    return xs, ys


# --------------------------------------------------------------------------------------
# Quaternions (x, y, z, w)
# --------------------------------------------------------------------------------------


def quat_normalize(q) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q)


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product a * b (apply b first, then a)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        dtype=np.float64,
    )


def quat_inverse(q) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return np.array([-q[0], -q[1], -q[2], q[3]]) / np.dot(q, q)


def quat_to_matrix(q) -> np.ndarray:
    """Unit quaternion -> 3x3 rotation matrix."""
    x, y, z, w = quat_normalize(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(m) -> np.ndarray:
    """3x3 rotation matrix -> unit quaternion (x, y, z, w) with w >= 0."""
    m = np.asarray(m, dtype=np.float64)
    tr = np.trace(m)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    q = quat_normalize([x, y, z, w])
    return q if q[3] >= 0 else -q


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(roll, pitch, yaw) radians -> quaternion, R = Rz(yaw) Ry(pitch) Rx(roll) (pybullet's)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def euler_from_quat(q) -> np.ndarray:
    """Quaternion -> (roll, pitch, yaw) radians, inverse of ``quat_from_euler``."""
    x, y, z, w = quat_normalize(q)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def quat_from_yaw(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def yaw_from_quat(q) -> float:
    """Yaw (rotation about world z, radians in (-pi, pi]) of a quaternion."""
    return float(euler_from_quat(q)[2])


def swing_twist(q) -> tuple[np.ndarray, float]:
    """Quaternion -> (swing rotation vector (2,) [rad] about world x and y, twist [rad]).

    ``q = swing * Rz(twist)``: the twist is the rotation about world z, the swing a rotation
    by ``|v|`` about the horizontal axis ``(v, 0) / |v|``. Inverse of ``quat_from_swing_twist``.
    """
    x, y, z, w = quat_normalize(q)
    n = math.hypot(z, w)
    twist = np.array([0.0, 0.0, z / n, w / n]) if n > 1e-12 else np.array([0.0, 0.0, 0.0, 1.0])
    s = quat_multiply(np.array([x, y, z, w]), quat_inverse(twist))
    if s[3] < 0:
        s = -s
    v = s[:2]
    sn = float(np.linalg.norm(v))
    angle = 2.0 * math.atan2(sn, s[3])
    return (v * (angle / sn) if sn > 1e-12 else np.zeros(2)), 2.0 * math.atan2(twist[2], twist[3])


def quat_from_swing_twist(swing, twist: float) -> np.ndarray:
    """(rotation vector (2,) [rad] about world x and y, twist [rad] about z) -> quaternion
    ``swing * Rz(twist)``; inverse of ``swing_twist``."""
    v = np.asarray(swing, dtype=np.float64)
    angle = float(np.linalg.norm(v))
    axis = v / angle if angle > 1e-12 else np.zeros(2)
    s = np.array([*(axis * math.sin(angle / 2)), 0.0, math.cos(angle / 2)])
    return quat_multiply(s, quat_from_yaw(twist))


def quat_rotate(q, v) -> np.ndarray:
    """Rotate vector(s) v (..., 3) by quaternion q."""
    return np.asarray(v, dtype=np.float64) @ quat_to_matrix(q).T


def quat_angle(a, b) -> float:
    """Angle (radians, [0, pi]) of the rotation between two quaternions."""
    d = abs(float(np.dot(quat_normalize(a), quat_normalize(b))))
    return float(2 * np.arccos(np.clip(d, -1.0, 1.0)))


# --------------------------------------------------------------------------------------
# Rigid poses: (position (3,), quaternion (4,))
# --------------------------------------------------------------------------------------


def pose_multiply(a, b) -> tuple[np.ndarray, np.ndarray]:
    """Compose poses: the pose b expressed in frame a, i.e. T_a @ T_b."""
    pa, qa = np.asarray(a[0], dtype=np.float64), np.asarray(a[1], dtype=np.float64)
    pb, qb = np.asarray(b[0], dtype=np.float64), np.asarray(b[1], dtype=np.float64)
    return pa + quat_rotate(qa, pb), quat_normalize(quat_multiply(qa, qb))


def pose_invert(a) -> tuple[np.ndarray, np.ndarray]:
    p, q = np.asarray(a[0], dtype=np.float64), np.asarray(a[1], dtype=np.float64)
    qi = quat_inverse(q)
    return -quat_rotate(qi, p), quat_normalize(qi)


def pose_to_matrix(pose) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(pose[1])
    m[:3, 3] = pose[0]
    return m


def transform_points(points, pose) -> np.ndarray:
    """Apply pose (p, q) to points (..., 3)."""
    return quat_rotate(pose[1], points) + np.asarray(pose[0], dtype=np.float64)


def yaw_error(yaw_a: float, yaw_b: float, symmetry: float) -> float:
    """Yaw difference folded by the object's rotational symmetry, radians in [0, symmetry/2].

    ``symmetry`` is the smallest rotation (radians) that maps the object onto itself:
    2*pi means no symmetry. A symmetry of 0 means rotation does not matter (returns 0).
    """
    if symmetry <= 0:
        return 0.0
    d = np.mod(yaw_a - yaw_b, symmetry)
    return float(min(d, symmetry - d))
