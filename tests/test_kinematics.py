"""Closed-form UR5e inverse kinematics against the numpy forward kinematics."""

import numpy as np

from lerobot_transporter.envs import kinematics as K
from lerobot_transporter.envs.assets import ur5e as spec
from lerobot_transporter.geometry import quat_from_euler, quat_to_matrix


def test_every_solution_reaches_the_pose_and_the_original_is_among_them():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 6)
        T = spec.forward_kinematics(q, link="tool0")
        sols = K.ik_solutions(T)
        assert 1 <= len(sols) <= 8
        for s in sols:
            assert np.allclose(spec.forward_kinematics(np.array(s), link="tool0"), T, atol=1e-7)
        assert any(np.allclose(np.mod(np.array(s) - q + np.pi, 2 * np.pi) - np.pi, 0, atol=1e-6) for s in sols)


def test_tip_ik_over_workspace_stays_in_limits_and_near_reference():
    rng = np.random.default_rng(1)
    ref = np.asarray(spec.HOME_JOINTS)
    for _ in range(200):
        pos = rng.uniform([0.25, -0.4, 0.0], [0.7, 0.4, 0.3])
        R = quat_to_matrix(quat_from_euler(0.0, 0.0, rng.uniform(-np.pi, np.pi)))
        q = K.solve_tip_ik(pos, R, ref)
        assert q is not None, pos
        F = spec.forward_kinematics(q)
        assert np.allclose(F[:3, 3], pos, atol=1e-7) and np.allclose(F[:3, :3], R, atol=1e-6)
        assert np.all(q >= np.asarray(spec.IK_LOWER_LIMITS) - 1e-9) and np.all(q <= np.asarray(spec.IK_UPPER_LIMITS) + 1e-9)
    # a small move from a configuration stays on its branch: the answer is close to it
    q0 = K.solve_tip_ik([0.5, 0.0, 0.1], np.eye(3), ref)
    q1 = K.solve_tip_ik([0.5, 0.0, 0.099], np.eye(3), q0)
    assert np.abs(q1 - q0).max() < 0.01


def test_unreachable_pose_gives_none():
    assert K.solve_tip_ik([2.0, 0.0, 0.1], np.eye(3), spec.HOME_JOINTS) is None


def test_wrist_never_drifts_past_the_urdf_limits():
    """A reference near the +-2 pi wrist limit must not push the answer past it."""
    ref = np.asarray(spec.HOME_JOINTS, dtype=float).copy()
    ref[5] = -6.0
    rng = np.random.default_rng(3)
    for _ in range(50):
        pos = rng.uniform([0.3, -0.3, 0.05], [0.7, 0.3, 0.3])
        R = quat_to_matrix(quat_from_euler(0.0, 0.0, rng.uniform(-np.pi, np.pi)))
        q = K.solve_tip_ik(pos, R, ref)
        assert q is not None
        assert np.all(q >= spec.JOINT_LOWER - 1e-9) and np.all(q <= spec.JOINT_UPPER + 1e-9)
        ref = q
