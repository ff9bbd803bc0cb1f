"""Pure tests of lerobot_transporter.fusion (no pybullet): back-projection, binning, fusion."""

from __future__ import annotations

import time

import numpy as np
import pytest

from lerobot_transporter import fusion
from lerobot_transporter.fusion import (
    RAVENS_CAMERAS,
    CameraConfig,
    add_color_noise,
    add_depth_noise,
    camera_to_world,
    depth_to_points,
    fuse_views,
    heightmap_from_points,
    reconstruct_heightmaps,
)
from lerobot_transporter.geometry import quat_from_euler, xyz_to_pix
from lerobot_transporter.schema import BOUNDS, HEIGHTMAP_SHAPE, PIXEL_SIZE

S = PIXEL_SIZE
X0, Y0 = BOUNDS[0, 0], BOUNDS[1, 0]


# --------------------------------------------------------------------------------------
# The straightforward rule (Ravens' ``ravens/utils/utils.py``), written as plainly as possible.
# --------------------------------------------------------------------------------------


def reference_heightmap(points, colors, bounds=BOUNDS, pixel_size=PIXEL_SIZE, shape=HEIGHTMAP_SHAPE):
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cols = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)
    height = np.zeros(shape, dtype=np.float32)
    color = np.zeros((*shape, 3), dtype=np.uint8)
    keep = np.ones(len(pts), dtype=bool)
    for a in range(3):
        keep &= (pts[:, a] >= bounds[a, 0]) & (pts[:, a] < bounds[a, 1])
    pts, cols = pts[keep], cols[keep]
    order = np.argsort(pts[:, 2], kind="stable")  # ascending z, ties keep pixel order
    for i in order:  # later writes win: the highest point, last among equals
        x, y, z = pts[i]
        c = min(max(int(np.floor((x - bounds[0, 0]) / pixel_size)), 0), shape[1] - 1)
        r = min(max(int(np.floor((y - bounds[1, 0]) / pixel_size)), 0), shape[0] - 1)
        height[r, c] = np.float32(z - bounds[2, 0])
        color[r, c] = cols[i]
    return color, height


def reference_fuse(views):
    colors = np.array([v[0] for v in views], dtype=np.float64)
    out_c = np.zeros(colors.shape[1:], dtype=np.uint8)
    for r in range(colors.shape[1]):
        for c in range(colors.shape[2]):
            seen = [colors[k, r, c] for k in range(len(views)) if colors[k, r, c].sum() > 0]
            if seen:
                out_c[r, c] = np.round(np.mean(seen, axis=0)).astype(np.uint8)
    return out_c, np.max([v[1] for v in views], axis=0)


def cell_centre(row, col, z):
    return [X0 + (col + 0.5) * S, Y0 + (row + 0.5) * S, z]


# --------------------------------------------------------------------------------------
# Cameras
# --------------------------------------------------------------------------------------


def test_ravens_cameras_match_facts():
    assert [c.name for c in RAVENS_CAMERAS] == ["front", "left", "right"]
    eulers = [(np.pi / 4, np.pi, -np.pi / 2), (np.pi / 4.5, np.pi, np.pi / 4), (np.pi / 4.5, np.pi, 3 * np.pi / 4)]
    positions = [(1.0, 0.0, 0.75), (0.0, 0.5, 0.75), (0.0, -0.5, 0.75)]
    for cam, euler, pos in zip(RAVENS_CAMERAS, eulers, positions):
        assert cam.image_size == (480, 640)
        assert cam.intrinsics == (450.0, 450.0, 320.0, 240.0)
        assert cam.zrange == (0.01, 10.0) and cam.noise is False
        assert cam.position == pos
        np.testing.assert_allclose(cam.rotation, quat_from_euler(*euler))
        # every camera looks down and toward the workspace centre
        look = cam.rotation_matrix @ [0, 0, 1]
        to_centre = np.array([0.5, 0.0, 0.0]) - pos
        assert look[2] < -0.7 and np.dot(look, to_centre / np.linalg.norm(to_centre)) > 0.95
    np.testing.assert_allclose(RAVENS_CAMERAS[0].rotation_matrix @ [0, 0, 1], [-np.sqrt(0.5), 0, -np.sqrt(0.5)], atol=1e-12)
    assert fusion.RAVENS_CAMERA_BY_NAME["left"] is RAVENS_CAMERAS[1]
    hash(RAVENS_CAMERAS[0])  # frozen and hashable


def test_camera_config_normalises_types():
    cam = CameraConfig("c", [4, 6], np.array([[10, 0, 3], [0, 11, 2], [0, 0, 1]]), np.zeros(3), [0, 0, 0, 1])
    assert cam.intrinsics == (10.0, 11.0, 3.0, 2.0) and cam.image_size == (4, 6)
    np.testing.assert_array_equal(cam.intrinsics_matrix, [[10, 0, 3], [0, 11, 2], [0, 0, 1]])


# --------------------------------------------------------------------------------------
# Back-projection and transforms
# --------------------------------------------------------------------------------------


def test_depth_to_points_known_values():
    depth = np.full((4, 6), 2.0, dtype=np.float32)
    depth[1, 5] = 3.0
    pts = depth_to_points(depth, (10.0, 20.0, 2.0, 1.0))
    assert pts.shape == (4, 6, 3) and pts.dtype == np.float64
    np.testing.assert_allclose(pts[1, 2], [0.0, 0.0, 2.0])  # principal point
    np.testing.assert_allclose(pts[0, 0], [-2 * 2.0 / 10, -1 * 2.0 / 20, 2.0])
    np.testing.assert_allclose(pts[1, 5], [3 * 3.0 / 10, 0.0, 3.0])
    np.testing.assert_allclose(pts[3, 4], [2 * 2.0 / 10, 2 * 2.0 / 20, 2.0])
    # a 3x3 K and a CameraConfig give the same
    k = [[10.0, 0, 2.0], [0, 20.0, 1.0], [0, 0, 1]]
    np.testing.assert_array_equal(depth_to_points(depth, k), pts)


def test_camera_to_world_pose():
    # camera 1 m above (0.5, 0.1, 0) looking straight down, image rows along world -y
    cam = CameraConfig("down", (4, 4), (1, 1, 2, 2), (0.5, 0.1, 1.0), quat_from_euler(np.pi, 0, 0))
    pts = np.array([[0.0, 0.0, 1.0], [0.2, 0.0, 1.0], [0.0, 0.3, 0.5]])
    out = camera_to_world(pts, cam)
    np.testing.assert_allclose(out, [[0.5, 0.1, 0.0], [0.7, 0.1, 0.0], [0.5, -0.2, 0.5]], atol=1e-12)
    ident = CameraConfig("id", (4, 4), (1, 1, 2, 2), (0, 0, 0), (0, 0, 0, 1))
    np.testing.assert_array_equal(camera_to_world(pts, ident), pts)


# --------------------------------------------------------------------------------------
# Binning
# --------------------------------------------------------------------------------------


def test_highest_point_wins_with_its_colour():
    pts = [cell_centre(10, 20, 0.05), cell_centre(10, 20, 0.10), cell_centre(10, 20, 0.07)]
    pts[1][0] += 0.3 * S  # still in the same cell
    cols = [[10, 0, 0], [0, 20, 0], [0, 0, 30]]
    color, height = heightmap_from_points(np.array(pts), np.array(cols, dtype=np.uint8))
    assert color.shape == (320, 160, 3) and color.dtype == np.uint8
    assert height.shape == (320, 160) and height.dtype == np.float32
    assert height[10, 20] == np.float32(0.10) and tuple(color[10, 20]) == (0, 20, 0)
    mask = np.ones((320, 160), dtype=bool)
    mask[10, 20] = False
    assert not height[mask].any() and not color[mask].any()  # empty cells: 0 and black


def test_ties_last_point_wins():
    pts = np.array([cell_centre(5, 5, 0.02)] * 3)
    cols = np.array([[1, 1, 1], [2, 2, 2], [3, 3, 3]], dtype=np.uint8)
    color, height = heightmap_from_points(pts, cols)
    assert tuple(color[5, 5]) == (3, 3, 3) and height[5, 5] == np.float32(0.02)


def test_half_open_bounds_and_floor_binning():
    x1, y1, z1 = BOUNDS[0, 1], BOUNDS[1, 1], BOUNDS[2, 1]
    inside = [
        [X0, Y0, 0.0],  # the min corner is inside -> (0, 0), height 0 but coloured
        [X0 + 0.999 * S, Y0 + 2.999 * S, 0.01],  # floor -> (2, 0)
        [X0 + 1.001 * S, Y0 + 3.001 * S, 0.02],  # just past a cell edge -> (3, 1)
        [np.nextafter(x1, 0), np.nextafter(y1, -1), np.nextafter(z1, 0)],  # just inside: clipped to the last cell
    ]
    outside = [[x1, 0.0, 0.05], [0.5, y1, 0.05], [0.5, 0.0, z1], [X0 - 1e-9, 0.0, 0.05], [0.5, Y0 - 1e-9, 0.05],
               [0.5, 0.0, -1e-9], [np.nan, 0.0, 0.05], [0.5, 0.0, np.inf]]  # fmt: skip
    pts = np.array(inside + outside)
    cols = np.full((len(pts), 3), 100, dtype=np.uint8)
    color, height = heightmap_from_points(pts, cols)
    filled = set(zip(*np.nonzero(color.sum(-1))))
    assert filled == {(0, 0), (2, 0), (3, 1), (319, 159)}
    assert height[0, 0] == 0 and height[2, 0] == np.float32(0.01) and height[3, 1] == np.float32(0.02)
    assert height[319, 159] == np.float32(np.nextafter(z1, 0))


def test_height_is_relative_to_z_min():
    bounds = np.array([[0.0, 0.1], [0.0, 0.1], [-0.05, 0.2]])
    color, height = heightmap_from_points(np.array([[0.05, 0.05, 0.0]]), np.array([[9, 9, 9]], np.uint8), bounds, 0.01, (10, 10))
    assert height[5, 5] == np.float32(0.05) and height.shape == (10, 10)


def test_fast_equals_reference_on_random_clouds():
    rng = np.random.default_rng(123)
    for trial in range(4):
        n = 20000
        pts = np.column_stack(
            [
                rng.uniform(X0 - 0.05, X0 + 0.1, n),  # 48 columns and some out of bounds
                rng.uniform(Y0 - 0.05, Y0 + 0.1, n),
                rng.uniform(-0.02, 0.3, n),
            ]
        )
        if trial % 2:
            pts[:, 2] = np.round(pts[:, 2], 2)  # many exact ties in z
        cols = rng.integers(0, 256, (n, 3), dtype=np.uint8)
        fast = heightmap_from_points(pts, cols)
        ref = reference_heightmap(pts, cols)
        np.testing.assert_array_equal(fast[0], ref[0])
        np.testing.assert_array_equal(fast[1], ref[1])


# --------------------------------------------------------------------------------------
# Fusion
# --------------------------------------------------------------------------------------


def test_fuse_views_mean_of_valid_views_and_max_height():
    shape = (2, 3)
    c1, c2, c3 = (np.zeros((*shape, 3), np.uint8) for _ in range(3))
    h1, h2, h3 = (np.zeros(shape, np.float32) for _ in range(3))
    c1[0, 0], c2[0, 0], c3[0, 0] = (10, 20, 30), (20, 40, 0), (0, 0, 0)  # view 3 did not see it
    c1[0, 1], c2[0, 1], c3[0, 1] = (1, 2, 3), (2, 3, 4), (0, 0, 1)  # all three valid
    c2[1, 2] = (7, 0, 0)  # seen by one view only
    h1[0, 0], h2[0, 0], h3[0, 0] = 0.01, 0.03, 0.02
    views = [(c1, h1), (c2, h2), (c3, h3)]
    color, height = fuse_views(views)
    assert tuple(color[0, 0]) == (15, 30, 15)
    assert tuple(color[0, 1]) == (1, 2, 3)  # (3, 5, 8) / 3 = (1, 1.67, 2.67) -> (1, 2, 3)
    assert tuple(color[1, 2]) == (7, 0, 0) and tuple(color[1, 0]) == (0, 0, 0)
    assert height[0, 0] == np.float32(0.03) and height.dtype == np.float32 and color.dtype == np.uint8
    c1[1, 1], c2[1, 1] = (2, 2, 2), (3, 3, 3)  # 2.5 -> 2
    assert tuple(fuse_views(views)[0][1, 1]) == (2, 2, 2)


def test_fuse_equals_reference_on_random_views():
    rng = np.random.default_rng(5)
    views = []
    for _ in range(3):
        c = rng.integers(0, 256, (20, 10, 3), dtype=np.uint8)
        c[rng.random((20, 10)) < 0.4] = 0
        views.append((c, rng.random((20, 10)).astype(np.float32)))
    got, ref = fuse_views(views), reference_fuse(views)
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])


# --------------------------------------------------------------------------------------
# Full reconstruction on ray-cast synthetic depth images of the Ravens cameras
# --------------------------------------------------------------------------------------

BOX = dict(centre=(0.55, -0.12), half=(0.03, 0.05), top=0.06)
FLOOR = 0.001


def synthetic_views(configs=RAVENS_CAMERAS):
    """Depth (metres along the optical axis) and colour of a floor at z=1 mm with one box.

    Rays are cast through the pixel grid with the same pinhole model as the fusion
    (ray of pixel (row, col) = R @ ((col - cx)/fx, (row - cy)/fy, 1), so the ray parameter
    is the depth) against the floor plane and the solid box (slab test).
    """
    lo = np.array([BOX["centre"][0] - BOX["half"][0], BOX["centre"][1] - BOX["half"][1], 0.0])
    hi = np.array([BOX["centre"][0] + BOX["half"][0], BOX["centre"][1] + BOX["half"][1], BOX["top"]])
    rgbs, depths = [], []
    for cfg in configs:
        h, w = cfg.image_size
        fx, fy, cx, cy = cfg.intrinsics
        cols, rows = np.meshgrid(np.arange(w), np.arange(h))
        ray_cam = np.stack([(cols - cx) / fx, (rows - cy) / fy, np.ones((h, w))], -1)
        ray = ray_cam @ cfg.rotation_matrix.T
        pos = np.array(cfg.position)
        t_floor = (FLOOR - pos[2]) / ray[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = (lo - pos) / ray
            t1 = (hi - pos) / ray
        t_in = np.minimum(t0, t1).max(-1)
        t_out = np.maximum(t0, t1).min(-1)
        on_box = (t_in <= t_out) & (t_in > 0)
        depths.append(np.where(on_box, t_in, t_floor).astype(np.float32))
        rgb = np.zeros((h, w, 3), np.uint8)
        rgb[:] = (50, 50, 50)
        rgb[on_box] = (200, 30, 30)
        rgbs.append(rgb)
    return rgbs, depths


def test_reconstruction_of_synthetic_scene():
    rgbs, depths = synthetic_views()
    color, height = reconstruct_heightmaps(rgbs, depths, RAVENS_CAMERAS)
    r, c = xyz_to_pix(BOX["centre"])
    assert abs(height[r, c] - BOX["top"]) < 1e-4 and tuple(color[r, c]) == (200, 30, 30)
    # the whole box top: cells fully inside it read the top height and its colour
    cx, cy = BOX["centre"]
    hx, hy = BOX["half"]
    c0, c1 = int(np.ceil((cx - hx - X0) / S)), int(np.floor((cx + hx - X0) / S)) - 1
    r0, r1 = int(np.ceil((cy - hy - Y0) / S)), int(np.floor((cy + hy - Y0) / S)) - 1
    top = height[r0 : r1 + 1, c0 : c1 + 1]
    np.testing.assert_allclose(top, BOX["top"], atol=1e-4)
    # the floor (everywhere the box top is not) reads 1 mm, grey, apart from cells no ray hit
    far = np.ones(HEIGHTMAP_SHAPE, bool)
    far[r0 - 3 : r1 + 4, c0 - 3 : c1 + 4] = False
    seen = color.sum(-1) > 0
    assert seen[far].mean() > 0.99
    np.testing.assert_allclose(height[far & seen], FLOOR, atol=1e-5)
    assert (color[far & seen] == 50).all()


def test_reconstruct_equals_composition_of_public_functions():
    rgbs, depths = synthetic_views()
    rng = np.random.default_rng(0)
    depths = [add_depth_noise(d, rng, 0.01) for d in depths]  # blur ties and bins
    fast = reconstruct_heightmaps(rgbs, depths, RAVENS_CAMERAS, fuse=False)
    for (fc, fh), rgb, d, cfg in zip(fast, rgbs, depths, RAVENS_CAMERAS):
        pts = camera_to_world(depth_to_points(d, cfg.intrinsics), cfg)
        rc, rh = heightmap_from_points(pts, rgb)
        np.testing.assert_array_equal(fc, rc)
        np.testing.assert_array_equal(fh, rh)
    fused = reconstruct_heightmaps(rgbs, depths, RAVENS_CAMERAS)
    ref = fuse_views(fast)
    np.testing.assert_array_equal(fused[0], ref[0])
    np.testing.assert_array_equal(fused[1], ref[1])


def test_reconstruction_is_fast():
    rgbs, depths = synthetic_views()
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        reconstruct_heightmaps(rgbs, depths, RAVENS_CAMERAS)
        best = min(best, time.perf_counter() - t)
    # Ravens' numpy code takes ~0.25 s here; we measure ~0.04 s (loose bound: shared CPU).
    assert best < 0.2, f"3-view reconstruction took {best:.3f} s"


# --------------------------------------------------------------------------------------
# Noise
# --------------------------------------------------------------------------------------


def test_noise_is_deterministic_and_well_formed():
    rgb = np.zeros((100, 100, 3), np.uint8)
    rgb[:50] = 255
    rgb[50:, :50] = 128
    a = add_color_noise(rgb, np.random.default_rng(7))
    b = add_color_noise(rgb, np.random.default_rng(7))
    c = add_color_noise(rgb, np.random.default_rng(8))
    assert a.dtype == np.uint8 and np.array_equal(a, b) and not np.array_equal(a, c)
    assert (a[:50] <= 255).all() and (a[50:, 50:] >= 0).all()
    mid = a[50:, :50].astype(int) - 128
    assert 2.0 < mid.std() < 3.2 and abs(mid.mean()) < 0.2  # int truncation: std a bit under 3

    depth = np.full((200, 200), 0.8, np.float32)
    d1 = add_depth_noise(depth, np.random.default_rng(1))
    d2 = add_depth_noise(depth, np.random.default_rng(1))
    assert d1.dtype == np.float32 and np.array_equal(d1, d2)
    assert abs((d1 - 0.8).std() - 0.003) < 2e-4


@pytest.mark.parametrize("shape", [(320, 160), (64, 32)])
def test_empty_input(shape):
    color, height = heightmap_from_points(np.zeros((0, 3)), np.zeros((0, 3), np.uint8), shape=shape)
    assert color.shape == (*shape, 3) and not color.any() and not height.any()
