"""PyBullet rendering: the agent RGB-D cameras and a direct top-down (orthographic) render.

Two ways to get the observation maps:

* the Ravens path: ``render_camera`` for each of the three ``fusion.RAVENS_CAMERAS``, then
  ``fusion.reconstruct_heightmaps`` (back-project, bin, highest-wins, fuse);
* the fast path: ``render_orthographic_maps`` renders one top-down orthographic image
  whose pixels are exactly the heightmap cells, giving colour, height and (optionally) the
  body id of every cell in a single, small (160 x 320 pixel) render.

Units and frames: metres, world frame, +z up; images are (H, W) row-major with row 0 at
the top of the picture; heightmaps are (rows, cols) = (y, x) as in ``schema``.

Renderer notes (pybullet 3.2.7). Under ``p.DIRECT`` without the EGL plugin every render
goes through pybullet's CPU TinyRenderer, whatever ``renderer`` flag is passed.
TinyRenderer honours an arbitrary projection matrix for x and y, but it clips at the near
and far distances that it derives from the matrix's z row *as if* it were a perspective
matrix (near = P23 / (P22 - 1), far = P23 / (P22 + 1)), and it reports the z-buffer as
0.5 * (1 - P22) + 0.5 * P23 / d for a fragment at eye distance d. The orthographic matrix
here therefore keeps orthographic x / y rows but a perspective-style z row
(P22 = -(f + n) / (f - n), P23 = -2 f n / (f - n)) with w = 1: near / far clipping then
works and the usual near / far formula turns the z-buffer back into distance. That z-row
trick is specific to TinyRenderer; with a real OpenGL renderer (the EGL plugin) use
``method="far"``, a standard perspective camera 1000 m up with a tiny field of view
(like Ravens' oracle camera). On TinyRenderer the two methods agree to 0.03 mm in height
and give the same body-id map.

Other TinyRenderer behaviour measured (and relied on or documented by the tests):

* Pixel sampling: image column j is sampled at NDC x = 2 j / W - 1 and image row i at
  NDC y = 1 - 2 (i + 1) / H (pixel corners, not centres). For the Ravens pinhole model
  (x = (col - cx) d / fx with cx = W / 2, cy = H / 2) the columns match exactly but each
  image row i shows the ray the model assigns to row i + 1, i.e. the true cy is 239, not
  240. The camera path keeps Ravens' cy = 240 (parity with the original); the effect is
  that surfaces seen by the 45-degree cameras reconstruct about 1.4-1.6 mm too high (a
  4 cm block reads ~0.0414 m, as in Ravens) and ~2 mm off sideways. With cy = 239 the
  heights are exact to 0.1 mm, but then about half of the points of the workspace top
  (exactly z = 0) round below z_min and are dropped, leaving ~15 % of the cells empty.
* Near / far clipping is per fragment (a plate crossing z_max keeps its part below).
* Back faces are culled: a box whose top is clipped away shows what lies beneath it.
* Segmentation costs next to nothing on TinyRenderer (within timing noise, <= 10 %);
  shadows cost ~50 % per render. Renders are deterministic (bit-identical on repeat).
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from ..fusion import CameraConfig, add_color_noise, add_depth_noise
from ..schema import BOUNDS, HEIGHTMAP_SHAPE, PIXEL_SIZE

__all__ = [
    "view_projection",
    "render_camera",
    "render_orthographic_maps",
    "zbuffer_to_depth",
    "ORTHO_CAMERA_HEIGHT",
    "FAR_CAMERA_DISTANCE",
    "FLOOR_TOLERANCE",
]

#: Height (metres) of the orthographic camera above ``bounds[2, 1]`` (its near plane).
ORTHO_CAMERA_HEIGHT = 1.0
#: Distance (metres) of the ``method="far"`` camera above ``bounds[2, 0]``.
FAR_CAMERA_DISTANCE = 1000.0
#: Surfaces this far (metres) below ``bounds[2, 0]`` still count as lying on it in the
#: top-down render (absorbs z-buffer rounding of the workspace top at exactly z = 0).
FLOOR_TOLERANCE = 1e-4
#: Extra depth (metres) rendered below ``bounds[2, 0]`` before the z filter is applied.
_FAR_MARGIN = 0.01


def _gl_matrix(m: np.ndarray) -> tuple[float, ...]:
    """Row-major 4x4 -> the column-major 16-tuple pybullet expects."""
    return tuple(float(v) for v in np.asarray(m, dtype=np.float64).T.reshape(-1))


def view_projection(config: CameraConfig) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """pybullet (view, projection) matrices of a camera, as 16-tuples (column-major).

    As in Ravens: the camera looks along its rotation applied to +z, with the "up" vector
    its rotation applied to -y; vertical field of view 2 * atan((H / 2) / fy), aspect
    W / H, near / far from ``config.zrange`` (metres).
    """
    rot = config.rotation_matrix
    position = np.asarray(config.position, dtype=np.float64)
    lookdir = rot @ np.array([0.0, 0.0, 1.0])
    updir = rot @ np.array([0.0, -1.0, 0.0])
    view = p.computeViewMatrix(position.tolist(), (position + lookdir).tolist(), updir.tolist())
    height, width = config.image_size
    fy = config.intrinsics[1]
    fov_deg = float(np.degrees(2.0 * np.arctan((height / 2.0) / fy)))
    near, far = config.zrange
    proj = p.computeProjectionMatrixFOV(fov_deg, width / height, near, far)
    return tuple(view), tuple(proj)


def zbuffer_to_depth(zbuffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """OpenGL-style z-buffer in [0, 1] -> linear distance along the optical axis (float64 m).

    d = 2 n f / (f + n - (2 z - 1) (f - n)); z = 1 (nothing drawn) gives d = far.
    """
    zb = np.asarray(zbuffer, dtype=np.float64)
    return (2.0 * near * far) / (far + near - (2.0 * zb - 1.0) * (far - near))


def _default_renderer(renderer: int | None) -> int:
    # Like Ravens: ask for the hardware renderer; pybullet falls back to TinyRenderer when
    # no OpenGL context exists (p.DIRECT without the EGL plugin).
    return p.ER_BULLET_HARDWARE_OPENGL if renderer is None else int(renderer)


def render_camera(
    client: int,
    config: CameraConfig,
    rng: np.random.Generator | None = None,
    segmentation: bool = False,
    shadow: bool = False,
    renderer: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Render one RGB-D camera.

    Args:
        client: pybullet physics client id.
        config: the camera (intrinsics, world pose, near / far, noise flag).
        rng: numpy Generator for the sensor noise; required when ``config.noise``.
        segmentation: also return the per-pixel body unique id (-1 where nothing).
            Off by default: pybullet is then asked for no mask (ER_NO_SEGMENTATION_MASK).
        shadow: render shadows (Ravens uses shadows; off by default here, it is slower).
        renderer: pybullet renderer flag (default ER_BULLET_HARDWARE_OPENGL, which is
            TinyRenderer under p.DIRECT unless the EGL plugin is loaded).

    Returns:
        ``(rgb, depth, seg)``: uint8 (H, W, 3); float32 (H, W) metres along the optical
        axis (``far`` where nothing was drawn); int32 (H, W) body ids or None.
    """
    height, width = config.image_size
    view, proj = view_projection(config)
    flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
    _, _, rgba, zbuf, seg = p.getCameraImage(
        width,
        height,
        viewMatrix=view,
        projectionMatrix=proj,
        shadow=int(bool(shadow)),
        flags=flags,
        renderer=_default_renderer(renderer),
        physicsClientId=client,
    )
    rgb = np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3])
    near, far = config.zrange
    depth = zbuffer_to_depth(np.asarray(zbuf, dtype=np.float32).reshape(height, width), near, far)
    depth = depth.astype(np.float32)
    if config.noise:
        if rng is None:
            raise ValueError(f"camera {config.name!r} has noise=True: pass a numpy Generator as rng")
        rgb = add_color_noise(rgb, rng)
        depth = add_depth_noise(depth, rng)
    seg_out = np.asarray(seg, dtype=np.int32).reshape(height, width) if segmentation else None
    return rgb, depth, seg_out


def _topdown_setup(bounds, pixel_size: float, shape, method: str):
    """View / projection matrices, near / far and eye height of the top-down camera."""
    rows, cols = int(shape[0]), int(shape[1])
    s = float(pixel_size)
    z_min, z_max = float(bounds[2, 0]), float(bounds[2, 1])
    # TinyRenderer samples pixel j of a row at NDC x = 2 j / W - 1 (the pixel's corner, not
    # its centre), and image row i at NDC y = 1 - 2 (i + 1) / H. With a frustum centred
    # half a cell past the grid centre, column j samples x_min + (j + 0.5) s and, after
    # the image is flipped upside down, row r samples y_min + (r + 0.5) s: the centre of
    # the heightmap cell (r, j) of ``fusion.heightmap_from_points``.
    eye_x = float(bounds[0, 0]) + (cols / 2.0 + 0.5) * s
    eye_y = float(bounds[1, 0]) + (rows / 2.0 + 0.5) * s
    half_w, half_h = cols * s / 2.0, rows * s / 2.0
    if method == "ortho":
        eye_z = z_max + ORTHO_CAMERA_HEIGHT
        near, far = eye_z - z_max, eye_z - z_min + _FAR_MARGIN
        proj = np.array(
            [
                [1.0 / half_w, 0.0, 0.0, 0.0],
                [0.0, 1.0 / half_h, 0.0, 0.0],
                # perspective-style z row (see the module docstring), w = 1
                [0.0, 0.0, -(far + near) / (far - near), -2.0 * far * near / (far - near)],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    elif method == "far":
        eye_z = z_min + FAR_CAMERA_DISTANCE
        near, far = eye_z - z_max, eye_z - z_min + _FAR_MARGIN
        # Cells have side s on the plane z = z_min (FAR_CAMERA_DISTANCE away); at z_max the
        # footprint shrinks by z_max / 1000 (<= 0.05 cell at the map's edge).
        ref = FAR_CAMERA_DISTANCE
        proj = np.array(
            [
                [ref / half_w, 0.0, 0.0, 0.0],
                [0.0, ref / half_h, 0.0, 0.0],
                [0.0, 0.0, -(far + near) / (far - near), -2.0 * far * near / (far - near)],
                [0.0, 0.0, -1.0, 0.0],
            ]
        )
    else:
        raise ValueError(f"method: expected 'ortho' or 'far', got {method!r}")
    view = p.computeViewMatrix([eye_x, eye_y, eye_z], [eye_x, eye_y, z_min], [0.0, 1.0, 0.0])
    return tuple(view), _gl_matrix(proj), near, far, eye_z


def render_orthographic_maps(
    client: int,
    bounds=BOUNDS,
    pixel_size: float = PIXEL_SIZE,
    shape: tuple[int, int] = HEIGHTMAP_SHAPE,
    segmentation: bool = True,
    shadow: bool = False,
    method: str = "ortho",
    renderer: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Render the top-down colour map, height map and body-id map directly.

    One camera looks straight down; its image pixel (row, col) samples the centre
    (x_min + (col + 0.5) s, y_min + (row + 0.5) s) of heightmap cell (row, col), i.e. the
    cell that ``fusion.heightmap_from_points`` bins such points into (rows follow +y,
    columns +x; the rendered image is flipped upside down to get there).

    z handling: the near plane sits exactly at ``bounds[2, 1]``, so everything above z_max
    (the arm at its home pose, tall stacks' tops) is clipped away and the render shows
    what lies beneath it. (The camera path drops those points too, but there they still
    occlude the camera behind them; here nothing above z_max occludes.) Surfaces below
    ``bounds[2, 0] - FLOOR_TOLERANCE`` and cells where nothing was drawn are empty:
    height 0, colour black, body id -1. Surfaces within ``FLOOR_TOLERANCE`` below z_min
    (the workspace top at z = 0 after z-buffer rounding) read height 0.

    Args:
        client: pybullet physics client id.
        bounds: 3x2 workspace bounds (x, y, z) x (min, max), metres.
        pixel_size: cell side, metres.
        shape: (rows, cols) = (y, x) of the maps.
        segmentation: also return the body unique id per cell (-1 = empty).
        shadow: render shadows (off by default).
        method: ``"ortho"`` (true orthographic, TinyRenderer only, default) or ``"far"``
            (perspective camera ``FAR_CAMERA_DISTANCE`` m up with a tiny field of view,
            for any renderer, e.g. EGL).
        renderer: pybullet renderer flag for ``method="far"`` (the ``"ortho"`` method
            always asks for ER_TINY_RENDERER).

    Returns:
        ``(color, height, seg)``: uint8 (rows, cols, 3); float32 (rows, cols) metres above
        z_min; int32 (rows, cols) body ids, or None without ``segmentation``.
    """
    bounds = np.asarray(bounds, dtype=np.float64)
    rows, cols = int(shape[0]), int(shape[1])
    view, proj, near, far, eye_z = _topdown_setup(bounds, pixel_size, shape, method)
    flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
    rend = p.ER_TINY_RENDERER if method == "ortho" else _default_renderer(renderer)
    _, _, rgba, zbuf, seg = p.getCameraImage(
        cols,
        rows,
        viewMatrix=view,
        projectionMatrix=proj,
        shadow=int(bool(shadow)),
        flags=flags,
        renderer=rend,
        physicsClientId=client,
    )
    zb = np.asarray(zbuf, dtype=np.float32).reshape(rows, cols)[::-1]
    z = eye_z - zbuffer_to_depth(zb, near, far)
    z_min, z_max = bounds[2, 0], bounds[2, 1]
    valid = (zb < 1.0) & (z >= z_min - FLOOR_TOLERANCE) & (z < z_max)

    height = np.where(valid, np.maximum(z - z_min, 0.0), 0.0).astype(np.float32)
    color = np.asarray(rgba, dtype=np.uint8).reshape(rows, cols, 4)[::-1, :, :3]
    color = np.where(valid[..., None], color, np.uint8(0))
    seg_out = None
    if segmentation:
        seg_out = np.asarray(seg, dtype=np.int32).reshape(rows, cols)[::-1]
        seg_out = np.where(valid, seg_out, np.int32(-1)).astype(np.int32)
    return color, height, seg_out
