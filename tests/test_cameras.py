"""Rendering tests (pybullet DIRECT, CPU TinyRenderer): cameras + fusion vs the top-down render.

Run ``python tests/test_cameras.py`` for a timing printout.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

p = pytest.importorskip("pybullet")

from lerobot_transporter.envs.cameras import (  # noqa: E402
    render_camera,
    render_orthographic_maps,
    view_projection,
)
from lerobot_transporter.fusion import RAVENS_CAMERAS, CameraConfig, reconstruct_heightmaps  # noqa: E402
from lerobot_transporter.geometry import quat_from_yaw, xyz_to_pix  # noqa: E402
from lerobot_transporter.schema import BOUNDS, PIXEL_SIZE  # noqa: E402

S = PIXEL_SIZE
X0, Y0 = BOUNDS[0, 0], BOUNDS[1, 0]
Z_MAX = BOUNDS[2, 1]

# name: (half extents (m), centre in pixel units (col, row) of the heightmap grid, rgba, yaw)
BOXES = {
    "red": ((0.02, 0.02, 0.02), (48.3, 96.3), (1.0, 0.0, 0.0, 1.0), 0.0),
    "green": ((0.03, 0.05, 0.05), (118.3, 192.3), (0.0, 0.8, 0.0, 1.0), 0.0),
    "blue": ((0.025, 0.04, 0.01), (80.0, 256.0), (0.0, 0.0, 1.0, 1.0), np.pi / 6),
    "tall": ((0.03, 0.03, 0.2), (32.3, 272.3), (1.0, 1.0, 0.0, 1.0), 0.0),  # top at 0.40 > z_max
}
# A box hovering above z_max over the middle of the workspace, like the arm at home.
FLOATER = ((0.05, 0.05, 0.025), (0.5, -0.05, 0.36), (1.0, 0.0, 1.0, 1.0))


def _box(client, half, pos, rgba, quat=(0, 0, 0, 1)):
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=client)
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    return p.createMultiBody(0, col, vis, basePosition=pos, baseOrientation=quat, physicsClientId=client)


def box_centre_xy(name):
    col, row = BOXES[name][1]
    return X0 + col * S, Y0 + row * S


def build_scene():
    """Ground, a dark-grey 0.5 x 1 m workspace slab with its top at z = 0, five boxes."""
    client = p.connect(p.DIRECT)
    ids = {
        "ground": _box(client, (2.0, 2.0, 0.05), (0.0, 0.0, -0.051), (0.35, 0.45, 0.75, 1.0)),
        "workspace": _box(client, (0.25, 0.5, 0.005), (0.5, 0.0, -0.005), (0.2, 0.2, 0.2, 1.0)),
    }
    for name, (half, _, rgba, yaw) in BOXES.items():
        x, y = box_centre_xy(name)
        ids[name] = _box(client, half, (x, y, half[2]), rgba, quat_from_yaw(yaw))
    ids["floater"] = _box(client, *FLOATER)
    return client, ids


@pytest.fixture(scope="module")
def scene():
    client, ids = build_scene()
    cams = [render_camera(client, cfg, segmentation=True) for cfg in RAVENS_CAMERAS]
    fused = reconstruct_heightmaps([c[0] for c in cams], [c[1] for c in cams], RAVENS_CAMERAS)
    ortho = render_orthographic_maps(client)
    far = render_orthographic_maps(client, method="far")
    yield dict(client=client, ids=ids, cams=cams, fused=fused, ortho=ortho, far=far)
    p.disconnect(client)


def test_render_camera_outputs(scene):
    client, ids = scene["client"], scene["ids"]
    rgb, depth, seg = scene["cams"][0]
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    assert seg.shape == (480, 640) and seg.dtype == np.int32
    assert 0.5 < depth.min() and depth.max() <= 10.0 + 1e-3  # far plane where nothing is drawn
    assert {ids["red"], ids["green"], ids["workspace"]} <= set(np.unique(seg).tolist())
    rgb2, depth2, seg2 = render_camera(client, RAVENS_CAMERAS[0])
    assert seg2 is None
    # the same scene rendered twice is bit-identical
    np.testing.assert_array_equal(rgb2, rgb)
    np.testing.assert_array_equal(depth2, depth)


def test_view_projection_matches_ravens_formula():
    cfg = RAVENS_CAMERAS[1]
    view, proj = view_projection(cfg)
    assert len(view) == 16 and len(proj) == 16
    vm = np.array(view).reshape(4, 4).T  # column-major -> row-major
    # the view matrix maps the camera position to the origin and the look direction to -z
    np.testing.assert_allclose(vm @ [*cfg.position, 1.0], [0, 0, 0, 1], atol=1e-5)
    look = cfg.rotation_matrix @ [0, 0, 1]
    np.testing.assert_allclose(vm[:3, :3] @ look, [0, 0, -1], atol=1e-5)
    pm = np.array(proj).reshape(4, 4).T
    assert pm[1, 1] == pytest.approx(450.0 / 240.0, rel=1e-6)  # vertical FOV from fy
    assert pm[0, 0] == pytest.approx(450.0 / 320.0, rel=1e-6)  # aspect W / H


def test_camera_noise_is_seeded():
    client, _ = build_scene()
    try:
        cfg = CameraConfig(**{**RAVENS_CAMERAS[0].__dict__, "noise": True, "image_size": (48, 64),
                              "intrinsics": (45.0, 45.0, 32.0, 24.0)})  # fmt: skip
        a = render_camera(client, cfg, rng=np.random.default_rng(3))
        b = render_camera(client, cfg, rng=np.random.default_rng(3))
        clean = render_camera(client, CameraConfig(**{**cfg.__dict__, "noise": False}))
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        assert not np.array_equal(a[0], clean[0]) and 0.001 < np.std(a[1] - clean[1]) < 0.005
        with pytest.raises(ValueError, match="rng"):
            render_camera(client, cfg)
    finally:
        p.disconnect(client)


@pytest.mark.parametrize("path", ["fused", "ortho"])
def test_box_tops_read_their_height(scene, path):
    color, height = scene[path][:2]
    # The camera path reads top surfaces ~1.4 mm high: TinyRenderer's image row i looks
    # along the ray of row i + 1 in the Ravens pinhole model (see test_tinyrenderer_row_offset).
    tol = 2.5e-3 if path == "fused" else 1e-4
    for name in ("red", "green", "blue"):
        half, _, rgba, _ = BOXES[name]
        pix = xyz_to_pix(box_centre_xy(name))
        assert abs(height[pix] - 2 * half[2]) < tol, (name, height[pix])
        assert int(np.argmax(color[pix])) == int(np.argmax(rgba[:3])) and color[pix].max() > 150


def test_paths_agree(scene):
    color, height = scene["fused"]
    ocolor, oheight, _ = scene["ortho"]
    dh = np.abs(height - oheight)
    # all cells, including the edges of boxes, the cells occluded by the floater and the
    # clipped tall box: 99.5 % measured
    assert (dh < 2e-3).mean() > 0.99
    seen = color.sum(-1) > 0
    assert seen.mean() > 0.99
    dc = np.abs(color.astype(int) - ocolor.astype(int)).max(-1)
    assert (dc[seen] <= 2).mean() > 0.98  # 99.2 % measured


def test_tinyrenderer_row_offset(scene):
    """With cy = 239 instead of Ravens' 240 the camera path reads heights within 0.1 mm."""
    cfgs = [CameraConfig(**{**c.__dict__, "intrinsics": (450.0, 450.0, 320.0, 239.0)}) for c in RAVENS_CAMERAS]
    cams = scene["cams"]
    _, height = reconstruct_heightmaps([c[0] for c in cams], [c[1] for c in cams], cfgs)
    for name in ("red", "green", "blue"):
        assert abs(height[xyz_to_pix(box_centre_xy(name))] - 2 * BOXES[name][0][2]) < 1e-4
    oheight = scene["ortho"][1]
    assert (np.abs(height - oheight) < 5e-4).mean() > 0.98


def test_far_method_matches_ortho(scene):
    (oc, oh, os_), (fc, fh, fs) = scene["ortho"], scene["far"]
    assert np.abs(fh - oh).max() < 1e-4
    np.testing.assert_array_equal(fs, os_)
    assert np.abs(fc.astype(int) - oc.astype(int)).max() <= 2


def test_ortho_orientation_and_footprints(scene):
    """Cell (row, col) shows the box exactly when the cell's centre lies on the box."""
    color, height, seg = scene["ortho"]
    assert color.shape == (320, 160, 3) and height.shape == (320, 160) and seg.shape == (320, 160)
    assert color.dtype == np.uint8 and height.dtype == np.float32 and seg.dtype == np.int32
    rows, cols = np.mgrid[0:320, 0:160]
    for name in ("red", "green"):
        half = BOXES[name][0]
        cx, cy = BOXES[name][1]
        hx, hy = half[0] / S, half[1] / S
        dx, dy = np.abs(cols + 0.5 - cx), np.abs(rows + 0.5 - cy)  # pixel units
        assert np.abs(dx - hx).min() > 0.1 and np.abs(dy - hy).min() > 0.1  # no cell centre on an edge
        expected = (dx < hx) & (dy < hy)
        np.testing.assert_array_equal(seg == scene["ids"][name], expected, err_msg=name)
    # the yawed box covers its area
    half = BOXES["blue"][0]
    area = (seg == scene["ids"]["blue"]).sum() * S * S
    assert area == pytest.approx(4 * half[0] * half[1], rel=0.05)
    # the slab fills the rest of the map, at height 0
    ws = seg == scene["ids"]["workspace"]
    assert (seg >= 0).all() and np.abs(height[ws]).max() < 1e-6


def test_nothing_above_z_max(scene):
    ids = scene["ids"]
    color, height, seg = scene["ortho"]
    assert ids["floater"] not in seg and height.max() < Z_MAX
    # the tall box's top (z = 0.40) is clipped and its inside faces are back-face culled:
    # its footprint shows what is beneath (the slab), height ~0
    assert ids["tall"] not in seg
    assert height[xyz_to_pix(box_centre_xy("tall"))] < 1e-3
    # the camera path drops those points as well: no magenta / yellow cell, no height >= z_max
    fcolor, fheight = scene["fused"]
    assert fheight.max() < Z_MAX
    magenta = (fcolor[..., 0] > 150) & (fcolor[..., 1] < 60) & (fcolor[..., 2] > 150)
    assert magenta.sum() == 0


def test_ortho_is_bit_identical_and_segmentation_optional(scene):
    client = scene["client"]
    again = render_orthographic_maps(client)
    for a, b in zip(again, scene["ortho"]):
        np.testing.assert_array_equal(a, b)
    color, height, seg = render_orthographic_maps(client, segmentation=False)
    assert seg is None
    np.testing.assert_array_equal(color, scene["ortho"][0])
    np.testing.assert_array_equal(height, scene["ortho"][1])


def test_ortho_other_bounds():
    """A smaller grid with z_min != 0: heights are relative to z_min, the slab is below it."""
    client, ids = build_scene()
    try:
        bounds = np.array([[0.3, 0.5], [-0.3, -0.1], [0.01, 0.05]])
        color, height, seg = render_orthographic_maps(client, bounds, 0.005, (40, 40))
        r, c = (int((box_centre_xy("red")[1] - bounds[1, 0]) / 0.005), int((box_centre_xy("red")[0] - bounds[0, 0]) / 0.005))
        assert seg[r, c] == ids["red"] and height[r, c] == pytest.approx(0.03, abs=1e-4)  # top at 0.04
        assert (seg[height == 0] == -1).all() and (color[seg == -1] == 0).all()  # the slab (z=0) is below z_min
    finally:
        p.disconnect(client)


# --------------------------------------------------------------------------------------
# Timing printout (not a test): python tests/test_cameras.py
# --------------------------------------------------------------------------------------


def _time(fn, n):
    fn()
    t = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t) / n


def main():
    client, _ = build_scene()
    cfg = RAVENS_CAMERAS[0]
    view, proj = view_projection(cfg)
    print("pybullet", p.getAPIVersion(), "- CPU TinyRenderer (p.DIRECT), test scene")
    for label, kw in [
        ("render_camera 640x480 (no seg, no shadow)", dict()),
        ("render_camera 640x480 + segmentation", dict(segmentation=True)),
        ("render_camera 640x480 + shadow", dict(shadow=True)),
        ("render_camera 640x480 seg + shadow (Ravens)", dict(segmentation=True, shadow=True)),
    ]:
        print(f"{label:48s} {_time(lambda kw=kw: render_camera(client, cfg, **kw), 5) * 1e3:7.1f} ms")
    flags_l = p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX
    t = _time(lambda: p.getCameraImage(640, 480, view, proj, shadow=1, flags=flags_l, physicsClientId=client), 5)
    print(f"{'raw getCameraImage, Ravens flags (obj+link, shadow)':48s} {t * 1e3:7.1f} ms")
    cams = [render_camera(client, c) for c in RAVENS_CAMERAS]
    rgbs, depths = [c[0] for c in cams], [c[1] for c in cams]
    t = _time(lambda: reconstruct_heightmaps(rgbs, depths, RAVENS_CAMERAS), 10)
    print(f"{'reconstruct_heightmaps (3 views, fusion only)':48s} {t * 1e3:7.1f} ms")

    def full():
        cs = [render_camera(client, c) for c in RAVENS_CAMERAS]
        reconstruct_heightmaps([c[0] for c in cs], [c[1] for c in cs], RAVENS_CAMERAS)

    print(f"{'3 renders + reconstruction':48s} {_time(full, 3) * 1e3:7.1f} ms")
    for label, kw in [
        ("render_orthographic_maps (with seg)", dict()),
        ("render_orthographic_maps (no seg)", dict(segmentation=False)),
        ("render_orthographic_maps method='far'", dict(method="far")),
    ]:
        print(f"{label:48s} {_time(lambda kw=kw: render_orthographic_maps(client, **kw), 10) * 1e3:7.1f} ms")
    p.disconnect(client)


if __name__ == "__main__":
    main()


def test_world_ground_is_not_drawn():
    """TinyRenderer draws a body without a visual shape from its collision shape; the World's
    infinite ground plane must not be drawn (it filled every image and cost 60% of a render):
    removing the ground body changes no pixel of any camera."""
    from lerobot_transporter.envs.world import World

    world = World()
    world.reset()
    try:
        with_ground = [render_camera(world.client, cfg)[0] for cfg in RAVENS_CAMERAS]
        p.removeBody(world.ground, physicsClientId=world.client)
        without = [render_camera(world.client, cfg)[0] for cfg in RAVENS_CAMERAS]
        for a, b in zip(with_ground, without):
            assert np.array_equal(a, b)
        assert len(np.unique(with_ground[0].reshape(-1, 3), axis=0)) > 1  # the workspace is drawn
    finally:
        world.close()
