"""The LeRobot feature dict of a Ravens demonstration dataset, and frames built from env output.

Pure: imports numpy and ``lerobot_transporter.schema`` only (no pybullet, no torch, no
lerobot), so the schema can be inspected and compared cheaply.

Frame layout (one LeRobot frame per stored observation)
-------------------------------------------------------
An episode of ``T`` oracle steps is stored as ``T + 1`` frames, as Ravens stores its demos
(each step: observation + action; then the final observation):

* frame ``t < T``: the observation before step ``t``, ``action`` = the action taken from it,
  ``next.reward`` = the reward that step returned, ``next.success`` = ``info["is_success"]``
  after it, ``next.done`` = False.
* frame ``T`` (the final observation): no action is taken from it; ``action`` repeats the
  previous action (so action statistics stay in the valid range; a 0-step episode stores an
  all-zero pose with identity quaternions), ``next.reward`` = 0, ``next.success`` = the final
  outcome, ``next.done`` = True (LeRobot's convention: True on an episode's last frame).
* ``gt.*``: the ground-truth object state of that frame's observation (``info`` of the reset or
  of the step that produced the observation), padded to the task's ``max_objects``.
* ``observation.environment_state`` (only when recorded with the env's ``include_state``): the
  same state as a policy input, in the ``schema`` "Environment state" layout (adds the body
  colours), exactly what ``--env.include_state=true`` gives the policy at evaluation.

Keys outside ``observation.*`` / ``action`` (``next.*``, ``gt.*``) are not policy inputs for
LeRobot (``dataset_to_policy_features`` skips them), so a policy trained on the dataset needs
exactly the env's observations. No key except real images contains the substring ``image``
(LeRobot's stats code keys on it).
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np

from .. import schema
from ..schema import (
    ACTION_DIM,
    ACTION_NAMES,
    CAMERA_IMAGE_SHAPE,
    CAMERA_NAMES,
    FEATURE_ACTION,
    FEATURE_COLOR,
    FEATURE_HEIGHTMAP,
    HEIGHTMAP_SHAPE,
)

#: Frames per second recorded in the dataset (one frame per primitive; the env's render fps).
DATASET_FPS = 2
IMAGE_NAMES = ["height", "width", "channels"]
DEPTH_INFO = {"is_depth_map": True, "depth_unit": "mm"}

FEATURE_REWARD = "next.reward"
FEATURE_DONE = "next.done"
FEATURE_SUCCESS = "next.success"
FEATURE_GT_POSES = "gt.object_poses"
FEATURE_GT_SIZES = "gt.object_sizes"
FEATURE_GT_MASK = "gt.object_mask"
FEATURE_GT_IDS = "gt.object_ids"

POSE_FIELDS = ("x", "y", "z", "qx", "qy", "qz", "qw")
SIZE_FIELDS = ("sx", "sy", "sz")

#: Per-episode metadata columns added to ``meta/episodes/*.parquet`` (LeRobot keeps extra
#: columns there; ``LeRobotDataset(...).meta.episodes[i]["ravens/seed"]`` reads them).
EPISODE_COLUMNS = {
    "ravens/seed": "int64",
    "ravens/split": "string",
    "ravens/total_reward": "float64",
    "ravens/success": "bool",
    "ravens/source": "string",
    "ravens/operator": "string",
}


def build_features(max_objects: int, include_cameras: bool = False,
                   include_state: bool = False, include_maps: bool = True) -> dict[str, dict[str, Any]]:
    """The LeRobot ``features`` dict of a Ravens dataset (user features only).

    Args:
        max_objects: the task's ``max_objects`` (length of the padded ground-truth state).
        include_cameras: add the raw 640x480 camera colour and depth images.
        include_state: add ``observation.environment_state`` (``schema.env_state_dim``).
        include_maps: keep the top-down colour and height maps; False leaves them out (a dataset
            for state-based policies only, which loads about 25 ms per frame faster here: the
            height map's 51,200 floats are most of a frame's load time).
    """
    if int(max_objects) < 1:
        raise ValueError(f"max_objects must be >= 1, got {max_objects}")
    n = int(max_objects)
    h, w = HEIGHTMAP_SHAPE
    feats: dict[str, dict[str, Any]] = {
        FEATURE_COLOR: {"dtype": "image", "shape": (h, w, 3), "names": list(IMAGE_NAMES)},
        # A plain float32 array, not a depth image: LeRobot's generic policies (ACT, ...)
        # feed every VISUAL feature to an RGB backbone and fail on one channel, while a
        # STATE array they ignore. Exact round trip; stats stay consistent because every
        # episode has at least 2 frames (see writer.MIN_FRAMES).
        FEATURE_HEIGHTMAP: {"dtype": "float32", "shape": (h, w), "names": ["rows", "cols"]},
        schema.FEATURE_STATE: {"dtype": "float32", "shape": (schema.STATE_DIM,), "names": list(schema.STATE_NAMES)},
        FEATURE_ACTION: {"dtype": "float32", "shape": (ACTION_DIM,), "names": list(ACTION_NAMES)},
        FEATURE_REWARD: {"dtype": "float32", "shape": (1,), "names": None},
        FEATURE_DONE: {"dtype": "bool", "shape": (1,), "names": None},
        FEATURE_SUCCESS: {"dtype": "bool", "shape": (1,), "names": None},
        FEATURE_GT_POSES: {
            "dtype": "float32",
            "shape": (n * 7,),
            "names": [f"obj{k}_{f}" for k in range(n) for f in POSE_FIELDS],
        },
        FEATURE_GT_SIZES: {
            "dtype": "float32",
            "shape": (n * 3,),
            "names": [f"obj{k}_{f}" for k in range(n) for f in SIZE_FIELDS],
        },
        FEATURE_GT_MASK: {"dtype": "bool", "shape": (n,), "names": [f"obj{k}" for k in range(n)]},
        FEATURE_GT_IDS: {"dtype": "int32", "shape": (n,), "names": [f"obj{k}" for k in range(n)]},
    }
    if not include_maps:
        del feats[FEATURE_COLOR], feats[FEATURE_HEIGHTMAP]
    if include_state:
        feats[schema.FEATURE_ENV_STATE] = {"dtype": "float32", "shape": (schema.env_state_dim(n),),
                                           "names": schema.env_state_names(n)}
    if include_cameras:
        ch, cw = CAMERA_IMAGE_SHAPE
        for cam in CAMERA_NAMES:
            feats[schema.camera_color_feature(cam)] = {
                "dtype": "image",
                "shape": (ch, cw, 3),
                "names": list(IMAGE_NAMES),
            }
            feats[schema.camera_depth_feature(cam)] = {
                "dtype": "image",
                "shape": (ch, cw, 1),
                "names": list(IMAGE_NAMES),
                "info": dict(DEPTH_INFO),
            }
    for key, ft in feats.items():
        assert "/" not in key, key
        assert ft["dtype"] == "image" or "image" not in key, key
    return feats


def normalize_features(features: dict) -> dict:
    """A JSON-comparable form of a feature dict (tuples -> lists, LeRobot's auto keys dropped)."""
    auto = {"timestamp", "frame_index", "episode_index", "index", "task_index"}
    out = {}
    for key in sorted(features):
        if key in auto:
            continue
        ft = features[key]
        norm = {"dtype": ft["dtype"], "shape": [int(s) for s in ft["shape"]], "names": ft.get("names")}
        if isinstance(norm["names"], tuple):
            norm["names"] = list(norm["names"])
        info = ft.get("info") or {}
        if "is_depth_map" in info or "depth_unit" in info:
            norm["depth"] = {"is_depth_map": info.get("is_depth_map"), "depth_unit": info.get("depth_unit")}
        out[key] = norm
    return out


def features_fingerprint(features: dict) -> str:
    """Short hash of the normalised feature dict: equal fingerprints, equal schemas."""
    blob = json.dumps(normalize_features(features), sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def describe_schema_difference(expected: dict, found: dict) -> str:
    """One line per differing feature between two feature dicts (for refusal messages)."""
    a, b = normalize_features(expected), normalize_features(found)
    lines = []
    for key in sorted(set(a) | set(b)):
        if key not in b:
            lines.append(f"  {key}: missing in the existing dataset")
        elif key not in a:
            lines.append(f"  {key}: only in the existing dataset")
        elif a[key] != b[key]:
            lines.append(f"  {key}: existing {b[key]} != requested {a[key]}")
    return "\n".join(lines) or "  (no feature differs)"


def _hold_action(prev: np.ndarray | None) -> np.ndarray:
    if prev is not None:
        return np.asarray(prev, np.float32).copy()
    out = np.zeros(ACTION_DIM, np.float32)
    out[schema.PICK_QUAT.stop - 1] = 1.0
    out[schema.PLACE_QUAT.stop - 1] = 1.0
    return out


def gt_state_features(info: dict, max_objects: int) -> dict[str, np.ndarray]:
    """``info``'s padded ground-truth state -> the flat ``gt.*`` feature arrays."""
    n = int(max_objects)
    poses = np.asarray(info["object_poses"], np.float32).reshape(n, 7)
    sizes = np.asarray(info["object_sizes"], np.float32).reshape(n, 3)
    return {
        FEATURE_GT_POSES: np.ascontiguousarray(poses.reshape(n * 7)),
        FEATURE_GT_SIZES: np.ascontiguousarray(sizes.reshape(n * 3)),
        FEATURE_GT_MASK: np.asarray(info["object_mask"], bool).reshape(n).copy(),
        FEATURE_GT_IDS: np.asarray(info["object_ids"], np.int32).reshape(n).copy(),
    }


def observation_features(obs: dict, include_cameras: bool = False, include_maps: bool = True) -> dict[str, np.ndarray]:
    """An env observation -> the observation features of one frame (exact values, no copy loss);
    ``include_maps=False`` leaves out the top-down maps (``build_features``)."""
    out = {schema.FEATURE_STATE: np.asarray(obs[schema.OBS_AGENT_POS], dtype=np.float32).reshape(schema.STATE_DIM).copy()}
    if include_maps:
        out[FEATURE_COLOR] = np.ascontiguousarray(obs[schema.OBS_PIXELS][schema.OBS_COLOR], dtype=np.uint8)
        out[FEATURE_HEIGHTMAP] = np.ascontiguousarray(np.asarray(obs[schema.OBS_HEIGHTMAP], dtype=np.float32))
    if schema.OBS_ENV_STATE in obs:  # an env built with include_state
        out[schema.FEATURE_ENV_STATE] = np.asarray(obs[schema.OBS_ENV_STATE], dtype=np.float32).reshape(-1).copy()
    if include_cameras:
        for cam in CAMERA_NAMES:
            out[schema.camera_color_feature(cam)] = np.ascontiguousarray(
                obs[schema.OBS_PIXELS][schema.camera_color_key(cam)], dtype=np.uint8
            )
            out[schema.camera_depth_feature(cam)] = np.ascontiguousarray(
                np.asarray(obs[schema.camera_depth_key(cam)], dtype=np.float32)[..., None]
            )
    return out


def episode_frames(
    observations: list[dict],
    actions: list[np.ndarray],
    rewards: list[float],
    infos: list[dict],
    task_description: str,
    max_objects: int,
    include_cameras: bool = False,
    include_maps: bool = True,
) -> list[dict[str, Any]]:
    """One episode's env output -> the list of LeRobot frames (``T + 1`` of them).

    Args:
        observations: ``T + 1`` observations (reset, then after each step).
        actions: the ``T`` actions taken.
        rewards: the ``T`` step rewards.
        infos: ``T + 1`` infos (reset, then each step's), each with ``is_success`` and the
            padded ground-truth state.
        task_description: the LeRobot ``task`` string of every frame.
    """
    t_steps = len(actions)
    if len(observations) != t_steps + 1 or len(infos) != t_steps + 1 or len(rewards) != t_steps:
        raise ValueError(
            f"episode_frames: expected T+1 observations/infos and T actions/rewards, got "
            f"{len(observations)} observations, {len(infos)} infos, {len(actions)} actions, "
            f"{len(rewards)} rewards"
        )
    frames = []
    for t in range(t_steps + 1):
        final = t == t_steps
        frame = observation_features(observations[t], include_cameras, include_maps)
        if final:
            action = _hold_action(actions[-1] if actions else None)
            reward, success = 0.0, bool(infos[t]["is_success"])
        else:
            action = np.asarray(actions[t], np.float32).reshape(ACTION_DIM).copy()
            reward, success = float(rewards[t]), bool(infos[t + 1]["is_success"])
        frame[FEATURE_ACTION] = action
        frame[FEATURE_REWARD] = np.array([reward], np.float32)
        frame[FEATURE_DONE] = np.array([final], bool)
        frame[FEATURE_SUCCESS] = np.array([success], bool)
        frame.update(gt_state_features(infos[t], max_objects))
        frame["task"] = str(task_description)
        frames.append(frame)
    return frames


__all__ = [
    "DATASET_FPS",
    "EPISODE_COLUMNS",
    "FEATURE_REWARD",
    "FEATURE_DONE",
    "FEATURE_SUCCESS",
    "FEATURE_GT_POSES",
    "FEATURE_GT_SIZES",
    "FEATURE_GT_MASK",
    "FEATURE_GT_IDS",
    "build_features",
    "normalize_features",
    "features_fingerprint",
    "describe_schema_difference",
    "episode_frames",
    "observation_features",
    "gt_state_features",
]
