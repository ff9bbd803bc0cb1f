"""Pure geometry: pixel <-> world, quaternions, poses (no simulator)."""

import numpy as np
import pytest

from lerobot_transporter import geometry as g
from lerobot_transporter.schema import HEIGHTMAP_SHAPE, PIXEL_SIZE


def test_pixel_world_round_trip_every_corner_and_random():
    rng = np.random.default_rng(0)
    pixels = [(0, 0), (319, 159), (0, 159), (319, 0)] + [tuple(rng.integers(0, s) for s in HEIGHTMAP_SHAPE) for _ in range(200)]
    for pix in pixels:
        xyz = g.pix_to_xyz(pix, 0.0)
        assert g.xyz_to_pix(xyz) == tuple(int(v) for v in pix)


def test_pixel_axes_row_is_y_col_is_x():
    assert np.allclose(g.pix_to_xyz((0, 0), 0.0), [0.25, -0.5, 0.0])
    x, y, _ = g.pix_to_xyz((10, 20), 0.0)
    assert x == pytest.approx(0.25 + 20 * PIXEL_SIZE) and y == pytest.approx(-0.5 + 10 * PIXEL_SIZE)


def test_pix_to_xyz_reads_height_from_map():
    hm = np.zeros(HEIGHTMAP_SHAPE, np.float32)
    hm[5, 7] = 0.04
    assert g.pix_to_xyz((5, 7), hm)[2] == pytest.approx(0.04)


def test_xyz_to_pix_clips_outside():
    assert g.xyz_to_pix((10.0, -10.0, 0)) == (0, HEIGHTMAP_SHAPE[1] - 1)


def test_euler_quaternion_round_trip_and_matrix():
    rng = np.random.default_rng(1)
    for _ in range(100):
        e = rng.uniform([-np.pi, -np.pi / 2 + 1e-3, -np.pi], [np.pi, np.pi / 2 - 1e-3, np.pi])
        q = g.quat_from_euler(*e)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        assert np.allclose(g.euler_from_quat(q), e, atol=1e-8)
        m = g.quat_to_matrix(q)
        assert np.allclose(m @ m.T, np.eye(3), atol=1e-12)
        assert g.quat_angle(g.matrix_to_quat(m), q) < 1e-6
        # R = Rz(yaw) Ry(pitch) Rx(roll)
        cr, sr, cp, sp, cy, sy = np.cos(e[0]), np.sin(e[0]), np.cos(e[1]), np.sin(e[1]), np.cos(e[2]), np.sin(e[2])
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        assert np.allclose(m, rz @ ry @ rx, atol=1e-12)


def test_pose_compose_invert():
    rng = np.random.default_rng(2)
    for _ in range(50):
        a = (rng.normal(size=3), g.quat_normalize(rng.normal(size=4)))
        b = (rng.normal(size=3), g.quat_normalize(rng.normal(size=4)))
        ab = g.pose_multiply(a, b)
        assert np.allclose(g.pose_to_matrix(ab), g.pose_to_matrix(a) @ g.pose_to_matrix(b), atol=1e-9)
        ident = g.pose_multiply(a, g.pose_invert(a))
        assert np.allclose(ident[0], 0, atol=1e-9) and g.quat_angle(ident[1], [0, 0, 0, 1]) < 1e-6
        pts = rng.normal(size=(5, 3))
        assert np.allclose(g.transform_points(pts, ab), g.transform_points(g.transform_points(pts, b), a))


def test_yaw_error_folds_symmetry():
    assert g.yaw_error(0.0, np.deg2rad(350), 2 * np.pi) == pytest.approx(np.deg2rad(10))
    assert g.yaw_error(0.0, np.deg2rad(95), np.pi / 2) == pytest.approx(np.deg2rad(5))
    assert g.yaw_error(0.0, np.deg2rad(123), 0.0) == 0.0
    assert g.yaw_from_quat(g.quat_from_yaw(1.2)) == pytest.approx(1.2)
