"""``RavensEnv``: a Ravens task as a gymnasium env that LeRobot's env loop runs.

Observation and action follow ``lerobot_transporter.schema`` (see its docstring):
``{"pixels": {"color": uint8 (320,160,3)}, "heightmap": float32 (320,160) mm,
"agent_pos": float32 (7,)}`` and a
float32 action of 14 numbers (pick pose, place pose). One ``step`` is one motion primitive
(pick-and-place, or push for sweeping) followed by settling.

Bad actions:

* wrong length, NaN/inf, or a quaternion that cannot be normalised: ``step`` raises
  ``InvalidActionError`` (a ``ValueError``) naming the field; nothing is executed.
* a pose outside the reachable workspace (more than ``schema.WORKSPACE_MARGIN`` outside the
  footprint in x/y, or z outside ``schema.ACTION_Z_RANGE``): a documented **no-op step**.
  The arm does not move, the reward is 0, the step counts towards the time limit and
  ``info["action_error"]`` says which pose was refused.
* a primitive that runs out of its simulation-step budget (an unreachable pose, say) ends
  there; ``info["primitive_ok"]`` is False and the episode continues.

pybullet is imported only when the env is constructed.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import schema
from ..schema import (
    ACTION_DIM,
    BOUNDS,
    CAMERA_IMAGE_SHAPE,
    CAMERA_NAMES,
    HEIGHTMAP_SHAPE,
    PIXEL_SIZE,
    InvalidActionError,
    check_action_in_workspace,
    decode_action,
    height_to_obs,
)
from .tasks import get_task_class
from .tasks.base import TASK_BOUNDS, resolve_split
from .video import VIDEO_FPS, EpisodeVideo, check_render_args

HEIGHTMAP_SOURCES = ("cameras", "orthographic")
#: Frames per second of recorded videos / datasets (one frame per primitive).
RENDER_FPS = 2


class RavensEnv(gym.Env):
    """A Ravens task in PyBullet (DIRECT mode, CPU renderer).

    Args:
        task: task name, one of ``lerobot_transporter.envs.tasks.TASKS``.
        render_mode: only ``"rgb_array"`` (one frame; see ``render_view``).
        heightmap_source: ``"cameras"`` fuses the three 640x480 RGB-D cameras as the paper
            does; ``"orthographic"`` renders the two maps directly from one top-down
            orthographic camera (much faster; agreement with the camera path is tested).
        include_cameras: also return the raw camera colour/depth images (costs three
            640x480 renders per observation with the orthographic source).
        include_state: also return ``environment_state``, the ground-truth object state
            (``schema`` "Environment state"; the GT-State baselines' input).
        camera_noise: Gaussian noise on camera colour (sigma 3) and depth (sigma 3 mm).
        split: object split for tasks that have one (``train``/``val``/``test``).
        oracle: the demonstrator behind ``oracle_action()``: ``"stochastic"`` (the paper's: the
            pick pixel uniform over the object's visible mask) or ``"deterministic"`` (the
            visible pixel nearest the object's origin: pick fixed relative to the object).
        hz: simulation rate (Hz).
        render_view: what ``render()`` shows: ``"topdown"`` (the colour map, one frame per
            step) or a Ravens camera (``"front"``, ``"left"``, ``"right"``, 640x480), recorded
            during each primitive at ``render_fps`` frames per simulated second once
            ``render()`` is called in an episode (``envs/video.py``).
        render_fps: capture rate of a camera ``render_view``; must divide ``hz``.
        episode_end: ``"full"`` (an episode ends when the task is solved or at the step limit)
            or ``"ravens"`` (also where the Ravens repository ends it earlier: palletizing-boxes
            after the first action that follows its last box's spawn, as in the paper's runs).
        mode: deprecated alias of ``split`` (warns).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(
        self,
        task: str = "block-insertion",
        render_mode: str | None = "rgb_array",
        heightmap_source: str = "cameras",
        include_cameras: bool = False,
        camera_noise: bool = False,
        split: str = "train",
        hz: int = 480,
        render_view: str = "topdown",
        render_fps: int = VIDEO_FPS,
        include_state: bool = False,
        oracle: str = "stochastic",
        episode_end: str = "full",
        *,
        mode: str | None = None,
    ):
        split = resolve_split(split, mode, "train", "RavensEnv")
        task_cls = get_task_class(task)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected 'rgb_array' or None, got {render_mode!r}")
        if heightmap_source not in HEIGHTMAP_SOURCES:
            raise ValueError(
                f"heightmap_source: expected one of {HEIGHTMAP_SOURCES}, got {heightmap_source!r}"
            )
        check_render_args(render_view, render_fps, hz)
        self.render_mode = render_mode
        self.heightmap_source = heightmap_source
        self.include_cameras = bool(include_cameras)
        self.include_state = bool(include_state)
        self.camera_noise = bool(camera_noise)
        self.ravens_task = task_cls(split=split, oracle=oracle, episode_end=episode_end)
        #: Task name and language goal as plain strings (LeRobot reads both).
        self.task = task
        self.task_description = self.ravens_task.description

        pixels = {"color": spaces.Box(0, 255, (*HEIGHTMAP_SHAPE, 3), np.uint8)}
        obs = {
            schema.OBS_HEIGHTMAP: spaces.Box(0.0, np.inf, HEIGHTMAP_SHAPE, np.float32),
            schema.OBS_AGENT_POS: spaces.Box(-np.inf, np.inf, (schema.STATE_DIM,), np.float32),
        }
        if self.include_cameras:
            for cam in CAMERA_NAMES:
                pixels[schema.camera_color_key(cam)] = spaces.Box(0, 255, (*CAMERA_IMAGE_SHAPE, 3), np.uint8)
                obs[schema.camera_depth_key(cam)] = spaces.Box(0.0, np.inf, CAMERA_IMAGE_SHAPE, np.float32)
        if self.include_state:
            from .state import task_env_state_dim

            obs[schema.OBS_ENV_STATE] = spaces.Box(-np.inf, np.inf, (task_env_state_dim(task),), np.float32)
        self.observation_space = spaces.Dict({"pixels": spaces.Dict(pixels), **obs})
        self.action_space = spaces.Box(-np.inf, np.inf, (ACTION_DIM,), np.float32)

        from .world import World

        self.world = World(hz=hz)
        self.robot = None
        self.rng = np.random.default_rng(0)
        self.oracle_rng = np.random.default_rng(0)
        self.episode_seed: int | None = None
        self._noise_rng = np.random.default_rng(0)
        self._last_obs: dict | None = None
        self._n_steps = 0
        self.render_view = render_view
        #: The camera-view video (``envs/video.py``); None with the default top-down render.
        self.video = None
        if render_view != "topdown":
            self.video = EpisodeVideo(render_view, fps=render_fps, hz=hz)
            self.metadata = {**self.metadata, "render_fps": self.video.fps, "render_view": render_view}

    # ---------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**31 - 1))
        self.episode_seed = int(seed)
        self.rng = np.random.default_rng(self.episode_seed)
        self.oracle_rng = np.random.default_rng([self.episode_seed, 1])
        self._noise_rng = np.random.default_rng([self.episode_seed, 2])
        from .robot import UR5e

        if self.video is not None:
            self.video.end_episode(self.world)
        self.world.reset()
        self.robot = UR5e(self.world.client, self.world.step, end_effector=self.ravens_task.end_effector)
        self.robot.reset()
        self.ravens_task.reset(self)
        self.world.settle()
        self._n_steps = 0
        obs = self._observe()
        return obs, self._info(primitive_ok=True, action_error="")

    def step(self, action):
        pick, place = decode_action(action)
        error = check_action_in_workspace(pick, place) or ""
        ok = True
        if self.video is not None:
            self.video.begin_step(self.world)
        if not error:
            ok = self._execute(pick, place)
        if self.video is not None:
            self.video.end_step(self.world)
        reward = self.ravens_task.reward(self)
        self._n_steps += 1
        terminated = bool(self.ravens_task.done())
        obs = self._observe()
        return obs, float(reward), terminated, False, self._info(primitive_ok=ok, action_error=error)

    def render(self):
        if self.video is not None:
            return self.video.render(self.world)
        if self._last_obs is None:
            return np.zeros((*HEIGHTMAP_SHAPE, 3), np.uint8)
        return self._last_obs["pixels"]["color"].copy()

    def pop_render_videos(self) -> list:
        """The camera-view videos (``video.EpisodeClip``) of the episodes recorded since the last
        call, the open one closed first; always empty with ``render_view="topdown"``."""
        return [] if self.video is None else self.video.pop()

    def limit_render_videos(self, n: int | None) -> None:
        """Record at most ``n`` more episode videos (None: every episode that is rendered)."""
        if self.video is not None:
            self.video.episodes_left = n

    def close(self):
        if getattr(self, "video", None) is not None:
            self.video.pop()
        if getattr(self, "world", None) is not None:
            self.world.close()
            self.world = None

    # ---------------------------------------------------------------- oracle
    def oracle_action(self) -> np.ndarray | None:
        """The scripted oracle's next action (14 float32), or None when it has none."""
        return self.ravens_task.oracle(self)

    def render_oracle(self):
        """Top-down orthographic (colour, height m, segmentation) over the task bounds.

        Used by the oracle and by free-space sampling (the role of Ravens' oracle camera).
        """
        from .cameras import render_orthographic_maps

        return render_orthographic_maps(self.world.client, TASK_BOUNDS, PIXEL_SIZE, segmentation=True)

    # ---------------------------------------------------------------- internals
    def _execute(self, pick, place) -> bool:
        from .primitives import pick_place, push

        task = self.ravens_task
        if task.primitive == "push":
            result = push(self.world, self.robot, pick.as_tuple(), place.as_tuple())
        else:
            result = pick_place(
                self.world,
                self.robot,
                pick.as_tuple(),
                place.as_tuple(),
                graspable=self.world.movable_bodies(),
                height=task.lift_height,
                speed=task.hold_speed,
            )
        self.world.settle()
        task.after_step(self)
        return bool(result.completed)

    def _observe(self) -> dict[str, Any]:
        from ..fusion import reconstruct_heightmaps
        from . import cameras

        client = self.world.client
        rng = self._noise_rng if self.camera_noise else None
        raw = None
        if self.heightmap_source == "cameras" or self.include_cameras:
            raw = [cameras.render_camera(client, cfg, rng=rng)[:2] for cfg in self._camera_configs()]
        if self.heightmap_source == "cameras":
            color, height = reconstruct_heightmaps(
                [r[0] for r in raw], [r[1] for r in raw], self._camera_configs(), BOUNDS, PIXEL_SIZE
            )
        else:
            color, height = cameras.render_orthographic_maps(client, BOUNDS, PIXEL_SIZE)[:2]
        obs: dict[str, Any] = {"pixels": {"color": np.ascontiguousarray(color, dtype=np.uint8)}}
        obs[schema.OBS_HEIGHTMAP] = height_to_obs(height)
        tip_pos, tip_quat = self.robot.tip_pose()
        obs[schema.OBS_AGENT_POS] = np.concatenate([tip_pos, tip_quat]).astype(np.float32)
        if self.include_cameras:
            for cam, (rgb, depth) in zip(CAMERA_NAMES, raw):
                obs["pixels"][schema.camera_color_key(cam)] = rgb
                obs[schema.camera_depth_key(cam)] = height_to_obs(depth)
        if self.include_state:
            from .state import env_state

            obs[schema.OBS_ENV_STATE] = env_state(self)
        self._last_obs = obs
        return obs

    def _camera_configs(self):
        from dataclasses import replace

        from ..fusion import RAVENS_CAMERAS

        if self.camera_noise:
            return [replace(c, noise=True) for c in RAVENS_CAMERAS]
        return list(RAVENS_CAMERAS)

    def object_state(self) -> dict[str, np.ndarray]:
        """Ground-truth state padded to the task's ``max_objects``, with a mask.

        ``object_ids`` int32 (-1 padding), ``object_poses`` float32 (N, 7) position m +
        quaternion xyzw, ``object_sizes`` float32 (N, 3) m, ``object_mask`` bool.
        """
        n = self.ravens_task.max_objects
        ids = np.full(n, -1, np.int32)
        poses = np.zeros((n, 7), np.float32)
        sizes = np.zeros((n, 3), np.float32)
        mask = np.zeros(n, bool)
        for k, (body, (pos, quat, size)) in enumerate(sorted(self.world.object_info().items())[:n]):
            ids[k], poses[k, :3], poses[k, 3:], sizes[k], mask[k] = body, pos, quat, size, True
        return {"object_ids": ids, "object_poses": poses, "object_sizes": sizes, "object_mask": mask}

    def _info(self, primitive_ok: bool, action_error: str) -> dict[str, Any]:
        total = self.ravens_task.total_reward
        info = {
            "is_success": bool(total > 0.99),
            "total_reward": float(total),
            "primitive_ok": bool(primitive_ok),
            "action_error": action_error,
            "episode_seed": int(self.episode_seed),
            "sim_steps": int(self.world.steps),
        }
        info.update(self.object_state())
        return info


__all__ = ["RavensEnv", "InvalidActionError", "HEIGHTMAP_SOURCES"]
