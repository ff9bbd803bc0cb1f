"""The one shape of the data: action layout, observation schema and workspace constants.

Every module of the project (env, datasets, policy, visualisation, teleop) takes these
definitions from here. This module imports neither pybullet nor torch, only numpy.

Frames and units
----------------
* World frame: robot base at the origin, +z up, metres.
* Workspace (the heightmap footprint): x in [0.25, 0.75], y in [-0.5, 0.5], z in [0, 0.28].
* Heightmap pixels are indexed ``(row, col)``: row follows +y, col follows +x.
  320 rows x 160 cols at 0.003125 m per pixel.
* Quaternions are ``(x, y, z, w)`` (pybullet's order). The identity quaternion means
  "suction pointing straight down"; yaw is a rotation about world +z.

Action
------
One flat ``float32`` vector of 14 numbers holding two poses::

    [0:3]   pick position  (x, y, z), metres, world frame
    [3:7]   pick rotation  quaternion (x, y, z, w)
    [7:10]  place position (x, y, z), metres, world frame
    [10:14] place rotation quaternion (x, y, z, w)

For the push primitive (sweeping) the two poses are the push start and end.

Environment state (``observation.environment_state``)
-----------------------------------------------------
The ground-truth state of a task's bodies, one slot of ``ENV_STATE_OBJECT_DIM`` = 14 numbers
per body, ``max_objects`` slots (the task's ``max_objects``), flat, slot after slot::

    slot k, numbers [14 k + i]:
    [0:3]   x, y, z        position of the body's base, metres, world frame
    [3:7]   qx, qy, qz, qw orientation quaternion (x, y, z, w)
    [7:10]  sx, sy, sz     size of the body's bounding box in its own frame, metres
    [10:13] r, g, b        colour of the body's (first) visual shape, in [0, 1]
    [13]    mask           1.0 for a body, 0.0 for a padding slot

Bodies fill the first slots in the order the task created them (pybullet body id, as
``info["object_ids"]``); the remaining slots are all zeros (mask 0). Fixed bodies (fixtures,
zones, bowls, pallets) are included, as Ravens' ``info`` does. Every task uses this layout; only
``max_objects`` differs (``env_state_dim``). The length of the vector of a task is
``14 * max_objects``: 28 for block-insertion, 224 for place-red-in-green, 714 for sweeping-piles.

Observation (what the gymnasium env returns)
--------------------------------------------
* ``obs["pixels"]["color"]``: uint8 (320, 160, 3), the fused top-down colour map.
  LeRobot's env loop turns it into ``observation.images.color``.
* ``obs["heightmap"]``: float32 (320, 160), height above the table in **millimetres**
  (LeRobot stores the height map as a depth image in mm, which round-trips exactly).
  LeRobot's env loop turns it into ``observation.heightmap``.
* ``obs["agent_pos"]``: float32 (7,), the tool tip pose (x, y, z m, qx, qy, qz, qw) at the
  time of the observation; LeRobot's env loop turns it into ``observation.state`` (what
  LeRobot's generic policies such as ACT expect as robot state).
* Only when asked for (``include_state=True``): ``obs["environment_state"]`` float32
  (``env_state_dim(max_objects)``,), the ground-truth object state in the layout below;
  LeRobot's env loop turns it into ``observation.environment_state`` (LeRobot's name for
  privileged state, the input of the GT-State baselines).
* Only when asked for (``include_cameras=True``): ``obs["pixels"]["<camera>"]`` uint8
  (480, 640, 3) raw camera colour and ``obs["depth_<camera>"]`` float32 (480, 640) raw
  camera depth in millimetres, for cameras ``front``, ``left``, ``right``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# --------------------------------------------------------------------------------------
# Workspace and heightmap geometry
# --------------------------------------------------------------------------------------

#: Workspace bounds in metres, rows x, y, z; columns (min, max). Agent bounds (z max 0.28).
BOUNDS = np.array([[0.25, 0.75], [-0.5, 0.5], [0.0, 0.28]], dtype=np.float64)
#: Side of one heightmap pixel, metres.
PIXEL_SIZE = 0.003125
#: Heightmap shape (rows, cols) = (y, x).
HEIGHTMAP_SHAPE = (320, 160)
#: Number of rows (along y) and columns (along x) of the heightmap.
HEIGHTMAP_ROWS, HEIGHTMAP_COLS = HEIGHTMAP_SHAPE
#: Millimetres per metre: the unit of the ``heightmap`` observation key.
HEIGHT_SCALE_MM = 1000.0
#: The object splits (``split``: the env's objects and the recorder's seed range; datasets
#: store each episode's as ``ravens/split``). Only assembling-kits draws other objects in
#: ``test``.
SPLITS = ("train", "val", "test")

# --------------------------------------------------------------------------------------
# Action layout
# --------------------------------------------------------------------------------------

ACTION_DIM = 14
PICK_POS = slice(0, 3)
PICK_QUAT = slice(3, 7)
PLACE_POS = slice(7, 10)
PLACE_QUAT = slice(10, 14)
#: Names of the 14 action numbers, used for the dataset ``action`` feature.
ACTION_NAMES = [
    "pick_x", "pick_y", "pick_z", "pick_qx", "pick_qy", "pick_qz", "pick_qw",
    "place_x", "place_y", "place_z", "place_qx", "place_qy", "place_qz", "place_qw",
]  # fmt: skip

#: How far outside the workspace footprint (metres, in x and y) a pose may lie and still be
#: executed; further out the env refuses the action (see ``check_action_in_workspace``).
WORKSPACE_MARGIN = 0.05
#: Allowed z range (metres) of an action pose.
ACTION_Z_RANGE = (-0.05, 0.5)

# --------------------------------------------------------------------------------------
# Observation keys
# --------------------------------------------------------------------------------------

OBS_PIXELS = "pixels"
OBS_COLOR = "color"
OBS_HEIGHTMAP = "heightmap"
OBS_AGENT_POS = "agent_pos"
#: Length and names of the robot state (tool tip pose).
STATE_DIM = 7
STATE_NAMES = ["tip_x", "tip_y", "tip_z", "tip_qx", "tip_qy", "tip_qz", "tip_qw"]
CAMERA_NAMES = ("front", "left", "right")
CAMERA_IMAGE_SHAPE = (480, 640)

#: Keys LeRobot's env loop (``preprocess_observation``) makes from the env observation; the
#: dataset features carry exactly these names so no rename map is ever needed.
FEATURE_COLOR = "observation.images.color"
FEATURE_HEIGHTMAP = "observation.heightmap"
FEATURE_ACTION = "action"
FEATURE_STATE = "observation.state"


#: Key of the ground-truth state in the env observation and its LeRobot feature name.
OBS_ENV_STATE = "environment_state"
FEATURE_ENV_STATE = "observation.environment_state"


def camera_color_key(camera: str) -> str:
    """Key inside ``obs["pixels"]`` of a raw camera colour image."""
    return camera


def camera_depth_key(camera: str) -> str:
    """Top-level observation key of a raw camera depth image (millimetres)."""
    return f"depth_{camera}"


def camera_color_feature(camera: str) -> str:
    return f"observation.images.{camera}"


def camera_depth_feature(camera: str) -> str:
    return f"observation.{camera_depth_key(camera)}"


# --------------------------------------------------------------------------------------
# Poses and action encoding
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Pose:
    """A rigid pose in the world frame: position (metres) and quaternion (x, y, z, w)."""

    position: np.ndarray
    quaternion: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", np.asarray(self.position, dtype=np.float64).reshape(3))
        object.__setattr__(self, "quaternion", np.asarray(self.quaternion, dtype=np.float64).reshape(4))

    def as_tuple(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return tuple(float(v) for v in self.position), tuple(float(v) for v in self.quaternion)


class InvalidActionError(ValueError):
    """An action vector that cannot be executed (wrong length, NaN/inf, bad quaternion)."""


def encode_action(pick: Pose, place: Pose) -> np.ndarray:
    """Two poses -> the env's flat float32 action vector of length ``ACTION_DIM``."""
    out = np.empty(ACTION_DIM, dtype=np.float32)
    out[PICK_POS] = pick.position
    out[PICK_QUAT] = pick.quaternion
    out[PLACE_POS] = place.position
    out[PLACE_QUAT] = place.quaternion
    return out


def decode_action(action) -> tuple[Pose, Pose]:
    """Flat action vector -> (pick pose, place pose), quaternions normalised.

    Raises ``InvalidActionError`` naming the field for a vector of the wrong length, a
    non-finite number, or a quaternion that cannot be normalised.
    """
    arr = np.asarray(action, dtype=np.float64)
    if arr.ndim != 1 or arr.shape[0] != ACTION_DIM:
        raise InvalidActionError(
            f"action: expected a flat vector of {ACTION_DIM} numbers "
            f"(pick xyz + quat xyzw, place xyz + quat xyzw), got shape {tuple(arr.shape)}"
        )
    bad = ~np.isfinite(arr)
    if bad.any():
        names = [ACTION_NAMES[i] for i in np.flatnonzero(bad)]
        raise InvalidActionError(f"action: non-finite value (NaN or inf) in {', '.join(names)}")
    poses = []
    for label, pos_sl, quat_sl in (("pick", PICK_POS, PICK_QUAT), ("place", PLACE_POS, PLACE_QUAT)):
        quat = arr[quat_sl]
        norm = float(np.linalg.norm(quat))
        if norm < 1e-6:
            raise InvalidActionError(
                f"action: {label} quaternion (x, y, z, w) = {quat.tolist()} has norm {norm:.3g}; "
                "expected a non-zero quaternion (it is normalised before use)"
            )
        poses.append(Pose(arr[pos_sl], quat / norm))
    return poses[0], poses[1]


def check_action_in_workspace(pick: Pose, place: Pose) -> str | None:
    """Return a message naming the first pose outside the reachable workspace, else None.

    A pose is accepted when its x, y lie within ``WORKSPACE_MARGIN`` of the workspace
    footprint and its z within ``ACTION_Z_RANGE``.
    """
    for label, pose in (("pick", pick), ("place", place)):
        x, y, z = pose.position
        (x0, x1), (y0, y1) = BOUNDS[0], BOUNDS[1]
        m = WORKSPACE_MARGIN
        if not (x0 - m <= x <= x1 + m and y0 - m <= y <= y1 + m):
            return (
                f"{label} position (x={x:.3f}, y={y:.3f}) m is outside the workspace "
                f"x in [{x0 - m:.2f}, {x1 + m:.2f}], y in [{y0 - m:.2f}, {y1 + m:.2f}]"
            )
        if not (ACTION_Z_RANGE[0] <= z <= ACTION_Z_RANGE[1]):
            return f"{label} height z={z:.3f} m is outside [{ACTION_Z_RANGE[0]}, {ACTION_Z_RANGE[1]}] m"
    return None


def height_to_obs(height_m: np.ndarray) -> np.ndarray:
    """Height map in metres -> the ``heightmap`` observation (float32 millimetres)."""
    return (np.asarray(height_m, dtype=np.float32) * np.float32(HEIGHT_SCALE_MM)).astype(np.float32)


def obs_to_height(height_mm: np.ndarray) -> np.ndarray:
    """The ``heightmap`` observation (millimetres) -> metres, float32."""
    return (np.asarray(height_mm, dtype=np.float32) / np.float32(HEIGHT_SCALE_MM)).astype(np.float32)


# --------------------------------------------------------------------------------------
# Environment state layout (observation.environment_state)
# --------------------------------------------------------------------------------------

#: Names of the 14 numbers of one object slot (module docstring, "Environment state").
ENV_STATE_FIELDS = ("x", "y", "z", "qx", "qy", "qz", "qw", "sx", "sy", "sz", "r", "g", "b", "mask")
ENV_STATE_OBJECT_DIM = len(ENV_STATE_FIELDS)
ENV_POS = slice(0, 3)
ENV_QUAT = slice(3, 7)
ENV_SIZE = slice(7, 10)
ENV_COLOR = slice(10, 13)
ENV_MASK = 13


def env_state_dim(max_objects: int) -> int:
    """Length of the environment state of a task with ``max_objects`` slots."""
    return ENV_STATE_OBJECT_DIM * int(max_objects)


def env_state_names(max_objects: int) -> list[str]:
    """Names of the environment state's numbers: ``obj<k>_<field>`` (dataset feature names)."""
    return [f"obj{k}_{f}" for k in range(int(max_objects)) for f in ENV_STATE_FIELDS]


def describe_env_state_layout(max_objects: int, task: str | None = None) -> str:
    """One line naming a layout, for error messages."""
    who = f"the {task} layout" if task else "the layout"
    return (f"{who}: {int(max_objects)} objects x {ENV_STATE_OBJECT_DIM} = {env_state_dim(max_objects)} numbers "
            f"(per object: {' '.join(ENV_STATE_FIELDS)})")


def encode_env_state(poses, sizes, colors, mask) -> np.ndarray:
    """Per-slot arrays -> the flat float32 environment state.

    ``poses`` (N, 7) position + quaternion xyzw, ``sizes`` (N, 3), ``colors`` (N, 3) RGB in
    [0, 1], ``mask`` (N,) bool; N is ``max_objects``. Slots whose mask is False are written as
    zeros whatever they hold.
    """
    m = np.asarray(mask, bool).reshape(-1)
    n = m.shape[0]
    out = np.zeros((n, ENV_STATE_OBJECT_DIM), np.float32)
    out[:, 0:7] = np.asarray(poses, np.float32).reshape(n, 7)
    out[:, ENV_SIZE] = np.asarray(sizes, np.float32).reshape(n, 3)
    out[:, ENV_COLOR] = np.asarray(colors, np.float32).reshape(n, 3)
    out[:, ENV_MASK] = 1.0
    out[~m] = 0.0
    return out.reshape(n * ENV_STATE_OBJECT_DIM)


def decode_env_state(state, max_objects: int | None = None, task: str | None = None) -> dict[str, np.ndarray]:
    """Flat environment state(s) (..., 14 N) -> ``poses`` (..., N, 7), ``sizes`` (..., N, 3),
    ``colors`` (..., N, 3) float32 and ``mask`` (..., N) bool.

    Raises ``ValueError`` naming the layout for a length that is not a whole number of slots,
    or not ``14 * max_objects`` when ``max_objects`` is given (``task`` only names it).
    """
    arr = np.asarray(state, np.float32)
    length = arr.shape[-1] if arr.ndim else 0
    if max_objects is not None and length != env_state_dim(max_objects):
        raise ValueError(f"environment state: got {length} numbers; expected "
                         f"{describe_env_state_layout(max_objects, task)}")
    if arr.ndim == 0 or length % ENV_STATE_OBJECT_DIM:
        raise ValueError(f"environment state: got {length} numbers, not a whole number of "
                         f"{ENV_STATE_OBJECT_DIM}-number object slots ({' '.join(ENV_STATE_FIELDS)})")
    slots = arr.reshape(*arr.shape[:-1], length // ENV_STATE_OBJECT_DIM, ENV_STATE_OBJECT_DIM)
    return {
        "poses": slots[..., 0:7].copy(),
        "sizes": slots[..., ENV_SIZE].copy(),
        "colors": slots[..., ENV_COLOR].copy(),
        "mask": slots[..., ENV_MASK] > 0.5,
    }
