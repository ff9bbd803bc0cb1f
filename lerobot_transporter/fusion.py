"""RGB-D cameras -> top-down colour map + height map (Ravens' reconstruction). Pure numpy.

No pybullet and no torch here: ``envs/cameras.py`` renders the images, this module turns
them into the observation.

Frames and units
----------------
* Camera frame (OpenCV-style pinhole): +z along the optical axis (the look direction),
  +x along image columns, +y along image rows (downwards in the image). Metres.
* World frame: robot base at the origin, +z up, metres (see ``schema``).
* A camera pose is ``(position, rotation)``: the camera frame expressed in the world frame,
  rotation as a quaternion (x, y, z, w); ``p_world = R @ p_camera + position``.
* Depth images hold the distance along the optical axis (camera-frame z), metres.
* Heightmaps are ``shape = (rows, cols) = (y, x)`` = (320, 160) cells of ``pixel_size``
  metres; cell (row, col) covers x in [x_min + col*s, x_min + (col+1)*s) and
  y in [y_min + row*s, y_min + (row+1)*s) (points are binned with floor). Heights are
  metres above ``bounds[2, 0]``.

The reconstruction rule (Ravens' ``ravens/utils/utils.py``, ``reconstruct_heightmaps``), implemented exactly:

1. back-project each depth pixel: x = (col - cx) * d / fx, y = (row - cy) * d / fy, z = d;
2. transform to world with the camera pose;
3. keep points inside the half-open bounds (>= min and < max on x, y and z);
4. bin with col = floor((x - x_min) / s), row = floor((y - y_min) / s), clipped to the
   grid; the highest point of each cell wins (height z - z_min and that point's colour).
   Ties in z are broken deterministically: among equally high points the one that comes
   last in row-major pixel order wins (what a stable ascending sort by z followed by
   in-order writes gives);
5. cells without a point stay at height 0 and colour black.

Fusion over views: a cell is valid in a view when its RGB sum is > 0; the fused colour
is the mean over the valid views (sum / max(1, count), rounded half-to-even to uint8)
and the fused height is the maximum over all views.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .geometry import quat_from_euler, quat_to_matrix
from .schema import BOUNDS, HEIGHTMAP_SHAPE, PIXEL_SIZE

__all__ = [
    "CameraConfig",
    "RAVENS_CAMERAS",
    "RAVENS_CAMERA_BY_NAME",
    "COLOR_NOISE_STD",
    "DEPTH_NOISE_STD",
    "depth_to_points",
    "camera_to_world",
    "heightmap_from_points",
    "fuse_views",
    "reconstruct_heightmaps",
    "add_color_noise",
    "add_depth_noise",
    "intrinsics_matrix",
]

#: Standard deviation of the colour noise, in 8-bit colour units (Ravens: 3).
COLOR_NOISE_STD = 3.0
#: Standard deviation of the depth noise, metres (Ravens: 0.003).
DEPTH_NOISE_STD = 0.003


# --------------------------------------------------------------------------------------
# Camera configuration
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole RGB-D camera.

    Attributes:
        name: camera name (``front``, ``left``, ``right`` for the agent cameras).
        image_size: (H, W) pixels.
        intrinsics: (fx, fy, cx, cy) in pixels; pixel (row, col) looks along the ray
            ((col - cx) / fx, (row - cy) / fy, 1) of the camera frame.
        position: camera origin in the world frame, metres.
        rotation: camera orientation in the world frame, quaternion (x, y, z, w); the
            camera looks along its +z axis and image rows run along its +y axis.
        zrange: (near, far) clipping distances along the optical axis, metres.
        noise: add Gaussian colour / depth noise when rendering.
    """

    name: str
    image_size: tuple[int, int]
    intrinsics: tuple[float, float, float, float]
    position: tuple[float, float, float]
    rotation: tuple[float, float, float, float]
    zrange: tuple[float, float] = (0.01, 10.0)
    noise: bool = False

    def __post_init__(self) -> None:
        size = tuple(int(v) for v in self.image_size)
        if len(size) != 2:
            raise ValueError(f"CameraConfig: image_size is (H, W), got {self.image_size!r}")
        intr = _intrinsics_tuple(self.intrinsics)
        object.__setattr__(self, "image_size", size)
        object.__setattr__(self, "intrinsics", intr)
        object.__setattr__(self, "position", tuple(float(v) for v in np.reshape(self.position, 3)))
        object.__setattr__(self, "rotation", tuple(float(v) for v in np.reshape(self.rotation, 4)))
        object.__setattr__(self, "zrange", tuple(float(v) for v in np.reshape(self.zrange, 2)))
        object.__setattr__(self, "noise", bool(self.noise))

    @property
    def rotation_matrix(self) -> np.ndarray:
        """3x3 rotation camera frame -> world frame."""
        return quat_to_matrix(self.rotation)

    @property
    def intrinsics_matrix(self) -> np.ndarray:
        """The 3x3 matrix K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return intrinsics_matrix(self.intrinsics)


def intrinsics_matrix(intrinsics) -> np.ndarray:
    """(fx, fy, cx, cy) -> 3x3 K. A 3x3 matrix is returned unchanged (as float64)."""
    fx, fy, cx, cy = _intrinsics_tuple(intrinsics)
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def _intrinsics_tuple(intrinsics) -> tuple[float, float, float, float]:
    if isinstance(intrinsics, CameraConfig):
        return intrinsics.intrinsics
    arr = np.asarray(intrinsics, dtype=np.float64)
    if arr.shape == (3, 3):
        return float(arr[0, 0]), float(arr[1, 1]), float(arr[0, 2]), float(arr[1, 2])
    if arr.size == 4:
        fx, fy, cx, cy = (float(v) for v in arr.reshape(-1))
        return fx, fy, cx, cy
    raise ValueError(f"intrinsics: expected (fx, fy, cx, cy) or a 3x3 matrix, got shape {arr.shape}")


def _ravens_camera(name: str, position, euler) -> CameraConfig:
    return CameraConfig(
        name=name,
        image_size=(480, 640),
        intrinsics=(450.0, 450.0, 320.0, 240.0),
        position=position,
        rotation=tuple(quat_from_euler(*euler)),
        zrange=(0.01, 10.0),
        noise=False,
    )


#: The three agent cameras of Ravens ("RealSense D415"), in fusion order front, left, right.
RAVENS_CAMERAS: tuple[CameraConfig, ...] = (
    _ravens_camera("front", (1.0, 0.0, 0.75), (np.pi / 4, np.pi, -np.pi / 2)),
    _ravens_camera("left", (0.0, 0.5, 0.75), (np.pi / 4.5, np.pi, np.pi / 4)),
    _ravens_camera("right", (0.0, -0.5, 0.75), (np.pi / 4.5, np.pi, 3 * np.pi / 4)),
)
RAVENS_CAMERA_BY_NAME: dict[str, CameraConfig] = {c.name: c for c in RAVENS_CAMERAS}


# --------------------------------------------------------------------------------------
# Back-projection and transforms (planar kernels shared by the public functions so that
# the public (H, W, 3) functions and the fast reconstruction give bit-identical numbers)
# --------------------------------------------------------------------------------------


@lru_cache(maxsize=16)
def _pixel_offsets(h: int, w: int, cx: float, cy: float) -> tuple[np.ndarray, np.ndarray]:
    """(col - cx) as a (1, W) row and (row - cy) as an (H, 1) column, float64, read-only."""
    u = (np.arange(w, dtype=np.float64) - cx)[None, :]
    v = (np.arange(h, dtype=np.float64) - cy)[:, None]
    u.setflags(write=False)
    v.setflags(write=False)
    return u, v


def _depth_to_xyz(depth: np.ndarray, intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth (H, W) metres -> camera-frame x, y, z planes (H, W) float64."""
    fx, fy, cx, cy = _intrinsics_tuple(intrinsics)
    d = np.asarray(depth, dtype=np.float64)
    if d.ndim != 2:
        raise ValueError(f"depth: expected an (H, W) image, got shape {d.shape}")
    u, v = _pixel_offsets(d.shape[0], d.shape[1], cx, cy)
    x = u * d
    x /= fx
    y = v * d
    y /= fy
    return x, y, d


def _rigid_xyz(x, y, z, rotation, position) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Apply p' = R p + t component-wise to coordinate planes (float64)."""
    r = quat_to_matrix(rotation)
    t = np.asarray(position, dtype=np.float64)
    out = []
    for i in range(3):
        o = x * r[i, 0]
        o += y * r[i, 1]
        o += z * r[i, 2]
        o += t[i]
        out.append(o)
    return out[0], out[1], out[2]


def depth_to_points(depth: np.ndarray, intrinsics) -> np.ndarray:
    """Back-project a depth image into camera-frame points.

    Args:
        depth: (H, W) distances along the optical axis, metres.
        intrinsics: (fx, fy, cx, cy) pixels, a 3x3 K matrix, or a ``CameraConfig``.

    Returns:
        (H, W, 3) float64 points in the camera frame, metres:
        x = (col - cx) * d / fx, y = (row - cy) * d / fy, z = d.
    """
    return np.stack(_depth_to_xyz(depth, intrinsics), axis=-1)


def camera_to_world(points: np.ndarray, config: CameraConfig) -> np.ndarray:
    """Camera-frame points (..., 3) metres -> world-frame points (..., 3) float64 metres.

    ``p_world = R(config.rotation) @ p_camera + config.position``.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape[-1] != 3:
        raise ValueError(f"points: expected shape (..., 3), got {pts.shape}")
    x, y, z = _rigid_xyz(pts[..., 0], pts[..., 1], pts[..., 2], config.rotation, config.position)
    return np.stack((x, y, z), axis=-1)


# --------------------------------------------------------------------------------------
# Points -> heightmap
# --------------------------------------------------------------------------------------


def _heightmap_from_xyz(x, y, z, colors, bounds, pixel_size, shape) -> tuple[np.ndarray, np.ndarray]:
    """Core of ``heightmap_from_points`` on flat coordinate arrays (float64) and (N, 3) colours."""
    bounds = np.asarray(bounds, dtype=np.float64)
    rows, cols = int(shape[0]), int(shape[1])
    valid = x >= bounds[0, 0]
    valid &= x < bounds[0, 1]
    valid &= y >= bounds[1, 0]
    valid &= y < bounds[1, 1]
    valid &= z >= bounds[2, 0]
    valid &= z < bounds[2, 1]
    idx = np.flatnonzero(valid)

    height = np.zeros(rows * cols, dtype=np.float32)
    color = np.zeros((rows * cols, 3), dtype=np.uint8)
    if idx.size == 0:
        return color.reshape(rows, cols, 3), height.reshape(rows, cols)

    zv = z[idx]
    c = np.floor((x[idx] - bounds[0, 0]) / pixel_size).astype(np.int64)
    r = np.floor((y[idx] - bounds[1, 0]) / pixel_size).astype(np.int64)
    np.clip(c, 0, cols - 1, out=c)
    np.clip(r, 0, rows - 1, out=r)
    cell = r * cols + c

    # Highest z per cell, then among the points reaching it the last one (largest index).
    top = np.full(rows * cols, -np.inf)
    np.maximum.at(top, cell, zv)
    reach = zv == top[cell]
    cand_cell = cell[reach]
    winner = np.full(rows * cols, -1, dtype=np.int64)
    np.maximum.at(winner, cand_cell, idx[reach])
    filled = np.flatnonzero(winner >= 0)
    src = winner[filled]

    height[filled] = (z[src] - bounds[2, 0]).astype(np.float32)
    color[filled] = colors[src]
    return color.reshape(rows, cols, 3), height.reshape(rows, cols)


def heightmap_from_points(
    points: np.ndarray,
    colors: np.ndarray,
    bounds=BOUNDS,
    pixel_size: float = PIXEL_SIZE,
    shape: tuple[int, int] = HEIGHTMAP_SHAPE,
) -> tuple[np.ndarray, np.ndarray]:
    """Bin a coloured world point cloud into a top-down colour map and height map.

    Args:
        points: (..., 3) world-frame points, metres (e.g. (H, W, 3) from one camera).
        colors: (..., 3) uint8 colours of the same points.
        bounds: 3x2 array, rows x, y, z, columns (min, max), metres; half-open.
        pixel_size: cell side, metres.
        shape: (rows, cols) = (y, x) of the map.

    Returns:
        ``(color, height)``: uint8 (rows, cols, 3) and float32 (rows, cols) metres above
        ``bounds[2, 0]``; the highest in-bounds point of each cell wins, empty cells are
        0 / black. See the module docstring for the exact rule and the tie-break.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cols = np.asarray(colors).reshape(-1, 3)
    if cols.shape[0] != pts.shape[0]:
        raise ValueError(f"colors: {cols.shape[0]} colours for {pts.shape[0]} points")
    return _heightmap_from_xyz(pts[:, 0], pts[:, 1], pts[:, 2], _as_uint8(cols), bounds, pixel_size, shape)


def _as_uint8(colors: np.ndarray) -> np.ndarray:
    if colors.dtype == np.uint8:
        return colors
    return np.clip(np.round(colors), 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------------------
# Fusion and the full reconstruction
# --------------------------------------------------------------------------------------


def fuse_views(views: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Fuse per-view ``(color, height)`` maps (in camera order) into one pair.

    Colour: mean over the views where the cell's RGB sum is > 0 (sum / max(1, count)),
    rounded half-to-even to uint8. Height: maximum over all views (metres, float32).
    """
    if len(views) == 0:
        raise ValueError("fuse_views: no views")
    total = np.zeros(np.shape(views[0][0]), dtype=np.uint16)
    count = np.zeros(total.shape[:-1], dtype=np.uint16)
    height = np.array(views[0][1], dtype=np.float32)
    for k, (c, h) in enumerate(views):
        c = np.asarray(c, dtype=np.uint8)
        total += c
        count += (c[..., 0] | c[..., 1] | c[..., 2]) != 0  # RGB sum > 0 (uint8 channels)
        if k:
            np.maximum(height, np.asarray(h, dtype=np.float32), out=height)
    np.maximum(count, 1, out=count)
    mean = total / count[..., None]
    return np.round(mean).astype(np.uint8), height


def reconstruct_heightmaps(
    rgbs: Sequence[np.ndarray],
    depths: Sequence[np.ndarray],
    configs: Sequence[CameraConfig],
    bounds=BOUNDS,
    pixel_size: float = PIXEL_SIZE,
    shape: tuple[int, int] = HEIGHTMAP_SHAPE,
    fuse: bool = True,
):
    """Camera images -> fused top-down maps (Ravens' ``reconstruct_heightmaps`` + fusion).

    Args:
        rgbs: per camera (H, W, 3) uint8 colour images.
        depths: per camera (H, W) depth images, metres along the optical axis.
        configs: the matching ``CameraConfig`` (intrinsics and world pose).
        bounds, pixel_size, shape: the heightmap grid (see ``heightmap_from_points``).
        fuse: if False, return the list of per-view ``(color, height)`` pairs instead.

    Returns:
        ``(color uint8 (rows, cols, 3), height float32 (rows, cols) metres)`` fused as in
        ``fuse_views`` (or the per-view list when ``fuse`` is False). Bit-identical to
        ``heightmap_from_points(camera_to_world(depth_to_points(d, cfg), cfg), rgb)``
        per view followed by ``fuse_views``.
    """
    if not (len(rgbs) == len(depths) == len(configs)):
        raise ValueError("reconstruct_heightmaps: rgbs, depths and configs differ in length")
    views = []
    for rgb, depth, cfg in zip(rgbs, depths, configs):
        xc, yc, zc = _depth_to_xyz(depth, cfg.intrinsics)
        x, y, z = _rigid_xyz(xc, yc, zc, cfg.rotation, cfg.position)
        col = _as_uint8(np.asarray(rgb)[..., :3].reshape(-1, 3))
        if col.shape[0] != x.size:
            raise ValueError(f"camera {cfg.name}: colour image and depth image differ in size")
        views.append(_heightmap_from_xyz(x.reshape(-1), y.reshape(-1), z.reshape(-1), col, bounds, pixel_size, shape))
    return fuse_views(views) if fuse else views


# --------------------------------------------------------------------------------------
# Sensor noise (Ravens' RealSense noise model, off for the agent cameras by default)
# --------------------------------------------------------------------------------------


def add_color_noise(rgb: np.ndarray, rng: np.random.Generator, std: float = COLOR_NOISE_STD) -> np.ndarray:
    """uint8 colour image + integer Gaussian noise (std in colour units), clipped to [0, 255].

    The noise is drawn as ``rng.normal(0, std, shape)`` and truncated toward zero to int,
    as in Ravens. Same generator state -> same noise.
    """
    rgb = np.asarray(rgb)
    noise = rng.normal(0.0, std, rgb.shape).astype(np.int32)
    return np.clip(rgb.astype(np.int32) + noise, 0, 255).astype(np.uint8)


def add_depth_noise(depth: np.ndarray, rng: np.random.Generator, std: float = DEPTH_NOISE_STD) -> np.ndarray:
    """Depth image (metres) + Gaussian noise of ``std`` metres; returns float32 metres."""
    depth = np.asarray(depth, dtype=np.float64)
    return (depth + rng.normal(0.0, std, depth.shape)).astype(np.float32)
