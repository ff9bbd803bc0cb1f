"""Closed-form inverse kinematics of the UR5e (standard DH), pure Python floats.

The UR arms have three parallel joint axes (2, 3, 4) and an offset wrist, which gives up to
eight closed-form solutions (shoulder left/right x wrist flip x elbow up/down).
``ik_solutions`` returns them all; ``solve_tip_ik`` picks, among those within the IK joint
limits, the one nearest to a reference configuration (the current joints) and checks it
against the forward kinematics. Exact, and far cheaper than iterative IK: the motion
primitives call it once per millimetre of descent.

Frames: the base at ``base_position`` with world axes; tool0 is the flange (DH frame 6);
the tool tip is tool0 composed with ``spec.T_TIP_IN_TOOL0``. Metres and radians.
Transforms inside are 3x4 row-major tuples of 12 floats (rotation | translation).
"""

from __future__ import annotations

import math

import numpy as np

from .assets import ur5e as spec

_A = [float(v) for v in spec.DH_A]
_D = [float(v) for v in spec.DH_D]
_CA = [math.cos(float(v)) for v in spec.DH_ALPHA]
_SA = [math.sin(float(v)) for v in spec.DH_ALPHA]
_TWO_PI = 2 * math.pi
#: Joint windows of the IK: Ravens' IK limits intersected with the URDF's joint limits
#: (a target outside the URDF limits could never be reached by the motors).
_LO = [max(float(a), float(b)) for a, b in zip(spec.IK_LOWER_LIMITS, spec.JOINT_LOWER)]
_HI = [min(float(a), float(b)) for a, b in zip(spec.IK_UPPER_LIMITS, spec.JOINT_UPPER)]


def _dh(theta: float, i: int) -> tuple:
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa, a, d = _CA[i], _SA[i], _A[i], _D[i]
    return (ct, -st * ca, st * sa, a * ct, st, ct * ca, -ct * sa, a * st, 0.0, sa, ca, d)


def _mul(m: tuple, n: tuple) -> tuple:
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11 = m
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11 = n
    return (
        a0 * b0 + a1 * b4 + a2 * b8, a0 * b1 + a1 * b5 + a2 * b9, a0 * b2 + a1 * b6 + a2 * b10,
        a0 * b3 + a1 * b7 + a2 * b11 + a3,
        a4 * b0 + a5 * b4 + a6 * b8, a4 * b1 + a5 * b5 + a6 * b9, a4 * b2 + a5 * b6 + a6 * b10,
        a4 * b3 + a5 * b7 + a6 * b11 + a7,
        a8 * b0 + a9 * b4 + a10 * b8, a8 * b1 + a9 * b5 + a10 * b9, a8 * b2 + a9 * b6 + a10 * b10,
        a8 * b3 + a9 * b7 + a10 * b11 + a11,
    )  # fmt: skip


def _inv(m: tuple) -> tuple:
    r0, r1, r2, tx, r4, r5, r6, ty, r8, r9, r10, tz = m
    return (
        r0, r4, r8, -(r0 * tx + r4 * ty + r8 * tz),
        r1, r5, r9, -(r1 * tx + r5 * ty + r9 * tz),
        r2, r6, r10, -(r2 * tx + r6 * ty + r10 * tz),
    )  # fmt: skip


def _from_matrix(T) -> tuple:
    T = np.asarray(T, dtype=np.float64)
    return tuple(float(v) for v in T[:3, :4].reshape(-1))


_TIP_IN_TOOL0 = _from_matrix(spec.T_TIP_IN_TOOL0)
_TOOL0_IN_TIP = _inv(_TIP_IN_TOOL0)


def _wrap(q: float) -> float:
    return (q + math.pi) % _TWO_PI - math.pi


def tool0_fk(q) -> tuple:
    """Tool0 pose in the base frame (3x4 tuple) at joints ``q`` (rad)."""
    m = _dh(q[0], 0)
    for i in range(1, 6):
        m = _mul(m, _dh(q[i], i))
    return m


def ik_solutions(T06, q6_default: float = 0.0) -> list[list[float]]:
    """All joint solutions (rad, each 6 floats in [-pi, pi)) for tool0 at ``T06``.

    ``T06`` is tool0 in the base frame (a 4x4 / 3x4 array or a 3x4 tuple). An unreachable
    pose gives an empty list. ``q6_default`` is used for the last joint at the wrist
    singularity (sin q5 = 0).
    """
    T = T06 if isinstance(T06, tuple) else _from_matrix(T06)
    r00, r01, r02, px, r10, r11, r12, py, r20, r21, r22, pz = T
    d4, d6, a2, a3 = _D[3], _D[5], _A[1], _A[2]
    x05, y05 = px - d6 * r02, py - d6 * r12
    r = math.hypot(x05, y05)
    if r < 1e-9 or abs(d4 / r) > 1:
        return []
    psi = math.atan2(y05, x05)
    phi = math.acos(d4 / r)
    out = []
    for q1 in (psi + phi + math.pi / 2, psi - phi + math.pi / 2):
        s1, c1 = math.sin(q1), math.cos(q1)
        c5 = (px * s1 - py * c1 - d4) / d6
        if abs(c5) > 1 + 1e-9:
            continue
        c5 = max(-1.0, min(1.0, c5))
        T1 = _mul(_inv(_dh(q1, 0)), T)
        for sign5 in (1.0, -1.0):
            q5 = sign5 * math.acos(c5)
            s5 = math.sin(q5)
            if abs(s5) < 1e-9:
                q6 = q6_default
            else:
                # Rows of the inverse rotation are the columns of T's rotation.
                q6 = math.atan2((-r01 * s1 + r11 * c1) / s5, (r00 * s1 - r10 * c1) / s5)
            T14 = _mul(T1, _inv(_mul(_dh(q5, 4), _dh(q6, 5))))
            # Joints 2-4 turn about parallel axes: frame 4's origin in frame 1 is the
            # planar two-link point (a2 c2 + a3 c23, a2 s2 + a3 s23, d4).
            x, y = T14[3], T14[7]
            c3 = (x * x + y * y - a2 * a2 - a3 * a3) / (2 * a2 * a3)
            if abs(c3) > 1 + 1e-9:
                continue
            c3 = max(-1.0, min(1.0, c3))
            for sign3 in (1.0, -1.0):
                q3 = sign3 * math.acos(c3)
                q2 = math.atan2(y, x) - math.atan2(a3 * math.sin(q3), a2 + a3 * math.cos(q3))
                # Frame 4 in frame 1 is Rz(q2 + q3 + q4) Rx(pi/2): read q4 off its x axis.
                q4 = math.atan2(T14[4], T14[0]) - q2 - q3
                out.append([_wrap(v) for v in (q1, q2, q3, q4, q5, q6)])
    return out


def solve_tip_ik(position, rotation, reference, base_position=(0.0, 0.0, 0.0), tol: float = 1e-6) -> np.ndarray | None:
    """Joints (rad, (6,)) putting the tool tip at ``position`` (m) with ``rotation`` (3x3).

    Each closed-form solution's angles are shifted by multiples of 2 pi to lie nearest to
    ``reference`` (then by one more 2 pi where that brings a joint inside its limit);
    among those within Ravens' IK limits and the URDF joint limits the one nearest to
    ``reference`` is returned, after a forward-kinematics check (``tol`` m). None when the
    pose is unreachable within the limits.
    """
    R = np.asarray(rotation, dtype=np.float64)
    pos = np.asarray(position, dtype=np.float64) - np.asarray(base_position, dtype=np.float64)
    tip = (
        float(R[0, 0]), float(R[0, 1]), float(R[0, 2]), float(pos[0]),
        float(R[1, 0]), float(R[1, 1]), float(R[1, 2]), float(pos[1]),
        float(R[2, 0]), float(R[2, 1]), float(R[2, 2]), float(pos[2]),
    )  # fmt: skip
    T06 = _mul(tip, _TOOL0_IN_TIP)
    ref = [float(v) for v in reference]
    best, best_d = None, math.inf
    for sol in ik_solutions(T06, q6_default=ref[5]):
        q, d, ok = [], 0.0, True
        for k in range(6):
            v = ref[k] + (sol[k] - ref[k] + math.pi) % _TWO_PI - math.pi
            if not _LO[k] - 1e-9 <= v <= _HI[k] + 1e-9:
                v = v + _TWO_PI if _LO[k] - 1e-9 <= v + _TWO_PI <= _HI[k] + 1e-9 else v - _TWO_PI
                if not _LO[k] - 1e-9 <= v <= _HI[k] + 1e-9:
                    ok = False
                    break
            q.append(v)
            d += (v - ref[k]) ** 2
        if ok and d < best_d:
            best, best_d = q, d
    if best is None:
        return None
    F = tool0_fk(best)
    if math.dist((F[3], F[7], F[11]), (T06[3], T06[7], T06[11])) > tol:
        return None
    return np.array(best)
