"""Eval videos that show the arm: a camera view captured *during* each motion primitive.

``RavensEnv(render_view="front")`` (LeRobot: ``--env.render_view=front``) renders the Ravens
front camera (640x480; also ``left`` / ``right``) instead of the top-down colour map, and, once
``render()`` has been called in an episode, captures one frame every ``hz / render_fps``
simulation steps while the primitive and the settling run (``World.on_step``), plus the
state at the end of the step. At the default ``VIDEO_FPS`` = 24 and 480 Hz that is one frame
every 20 simulation steps, so the video plays in simulated real time: a block-insertion
pick-and-place (about 850 simulation steps) is some 44 frames, 1.8 s. ``metadata["render_fps"]``
is that capture rate. The frames of an episode are encoded as they come (libx264, as
LeRobot's ``write_video``) into an in-memory MP4, so memory stays at the encoded size
(``EpisodeVideo.keep_step_frames = True`` also keeps the raw frames of the last step).

Nothing is rendered unless a video was asked for: the default view (``topdown``) keeps
``render()`` as it was (the observation's colour map, no capture, no hook), and with a camera
view an episode whose ``render()`` is never called costs nothing either (LeRobot's
``lerobot-eval`` calls it only for the episodes it writes videos of: the first 10 of an eval,
none with ``--eval.recording=true``).

Why LeRobot needs two small hooks (``install_lerobot_eval_hooks``). ``lerobot-eval``
(``lerobot/scripts/lerobot_eval.py``, LeRobot 0.6) calls ``render()`` once after the reset and
once after every step, stacks the frames (one array per step, all the same shape) and writes
``frames[: done_index + 1]``: the frame after the last step is cut (the vector env has already
auto-reset by then). One frame per step cannot show a primitive, and a step's frames returned
after it would lose the final action, the one that succeeds. So ``render()`` keeps gymnasium's
contract (one ``(480, 640, 3)`` frame: the current view) and the env records the whole episode
itself; ``RavensEnvConfig.create_envs`` installs, only when a camera view is chosen:

* a wrapper of ``lerobot_eval.rollout``: when the rollout renders a Ravens camera-view env, it
  limits each sub-env to one video per rollout, and after the rollout collects each sub-env's
  episode video (``env.call``, so async vector envs work too) keyed by its first frame;
* a wrapper of ``lerobot_eval.write_video``: when the first frame LeRobot is about to write is
  the first frame of a collected video, it writes that MP4 to LeRobot's path instead (the same
  ``eval_episode_<n>.mp4``, listed in ``eval_info.json`` as usual).

Both pass every other call through unchanged, and neither is installed with the default view.
"""

from __future__ import annotations

import functools
import hashlib
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: ``render_view`` values: the top-down colour map (the observation) or one of the Ravens
#: RGB cameras of ``fusion.RAVENS_CAMERAS``.
RENDER_VIEWS = ("topdown", "front", "left", "right")
#: Capture rate of the camera views, frames per simulated second (one frame every 20
#: simulation steps at 480 Hz): the videos play in simulated real time.
VIDEO_FPS = 24


def check_render_args(view: str, fps: int, hz: int = 480) -> None:
    """ValueError unless ``view`` is a ``RENDER_VIEWS`` entry and, for a camera view, ``fps``
    divides ``hz`` (default: ``world.SIM_HZ``, the rate LeRobot's env runs at)."""
    if view not in RENDER_VIEWS:
        raise ValueError(f"render_view: expected one of {RENDER_VIEWS}, got {view!r}")
    if view != "topdown" and (int(fps) < 1 or int(hz) % int(fps)):
        raise ValueError(f"render_fps: expected a divisor of the simulation rate {hz} Hz, got {fps}")


def frame_key(frame: np.ndarray) -> str:
    """A digest of a frame's bytes: how the eval hook matches LeRobot's frames to a video."""
    return hashlib.sha1(np.ascontiguousarray(frame, dtype=np.uint8).tobytes()).hexdigest()


@dataclass(frozen=True)
class EpisodeClip:
    """One episode's camera-view video: an MP4 (H.264, yuv420p) held in memory."""

    key: str  # frame_key of the first frame
    mp4: bytes
    n_frames: int
    fps: int

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_bytes(self.mp4)
        return path


class _Mp4:
    """An MP4 encoded frame by frame into memory (the settings of LeRobot's write_video)."""

    def __init__(self, fps: int, height: int, width: int):
        import av

        self._av = av
        self._buffer = io.BytesIO()
        self._container = av.open(self._buffer, mode="w", format="mp4")
        self._stream = self._container.add_stream("libx264", rate=fps)
        self._stream.width, self._stream.height = width, height
        self._stream.pix_fmt = "yuv420p"
        self.n_frames = 0

    def add(self, frame: np.ndarray) -> None:
        for packet in self._stream.encode(self._av.VideoFrame.from_ndarray(frame, format="rgb24")):
            self._container.mux(packet)
        self.n_frames += 1

    def close(self) -> bytes:
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
        return self._buffer.getvalue()


class EpisodeVideo:
    """Camera-view frames of a ``RavensEnv``: ``render()``, the capture during a step, the
    episode's MP4.

    An episode's video starts at its first ``render()`` (when ``episodes_left`` allows) and
    records every later step until ``end_episode()`` (the env's next reset, or ``pop()``).
    """

    def __init__(self, view: str, fps: int = VIDEO_FPS, hz: int = 480):
        check_render_args(view, fps, hz)
        from ..fusion import RAVENS_CAMERA_BY_NAME

        self.view = view
        self.camera = RAVENS_CAMERA_BY_NAME[view]
        self.fps = int(fps)
        #: Simulation steps between two captured frames.
        self.every = int(hz) // self.fps
        #: Videos still to record (None: every episode whose render() is called).
        self.episodes_left: int | None = None
        #: Keep the raw frames of the last step in ``step_frames`` (off: 0.9 MB a frame).
        self.keep_step_frames = False
        #: Raw frames captured during the last step (uint8 (480, 640, 3) each, end state last).
        self.step_frames: list[np.ndarray] = []
        self._frame: np.ndarray | None = None  # the current view, while the scene is unchanged
        self._mp4: _Mp4 | None = None
        self._key = ""
        self._finished: list[EpisodeClip] = []
        #: Frames captured during the last step.
        self.step_captures = 0

    @property
    def shape(self) -> tuple[int, int, int]:
        return (*self.camera.image_size, 3)

    @property
    def recording(self) -> bool:
        return self._mp4 is not None

    def _render(self, world) -> np.ndarray:
        from .cameras import render_camera

        return render_camera(world.client, self.camera)[0]

    def _add(self, frame: np.ndarray) -> None:
        if self.keep_step_frames:
            self.step_frames.append(frame)
        self._mp4.add(frame)
        self.step_captures += 1

    # ------------------------------------------------------------ env hooks
    def render(self, world) -> np.ndarray:
        """The current view; the first call of an episode starts its video."""
        if self._frame is None:
            self._frame = self._render(world)
        if self._mp4 is None and (self.episodes_left is None or self.episodes_left > 0):
            height, width, _ = self.shape
            self._mp4 = _Mp4(self.fps, height, width)
            self._key = frame_key(self._frame)
            self._mp4.add(self._frame)
            if self.episodes_left is not None:
                self.episodes_left -= 1
        return self._frame.copy()

    def begin_step(self, world) -> None:
        """Before a step's primitive: capture every ``every`` simulation steps from here on."""
        self._frame = None
        self.step_frames, self.step_captures = [], 0
        if self._mp4 is None:
            return
        start = world.steps

        def on_step(steps: int) -> None:
            if (steps - start) % self.every == 0:
                self._add(self._render(world))

        world.on_step = on_step

    def end_step(self, world) -> None:
        """After the step (primitive, settling, the task's after_step): the end state."""
        world.on_step = None
        if self._mp4 is not None:
            self._frame = self._render(world)
            self._add(self._frame)

    def end_episode(self, world=None) -> None:
        """Close the episode's video (kept for ``pop``); the next ``render()`` starts another."""
        if world is not None:
            world.on_step = None
        self._frame = None
        if self._mp4 is not None:
            n = self._mp4.n_frames
            self._finished.append(EpisodeClip(self._key, self._mp4.close(), n, self.fps))
            self._mp4 = None

    def pop(self) -> list[EpisodeClip]:
        """The videos recorded since the last call, the open one closed first."""
        self.end_episode()
        clips, self._finished = self._finished, []
        return clips


# ---------------------------------------------------------------- lerobot-eval hooks
#: Videos collected by the rollout hook, by first frame: frame_key -> (id of the vector env, clip).
_CLIPS: dict[str, tuple[int, EpisodeClip]] = {}
_HOOKED = "__ravens_video_hook__"


def _records_videos(env) -> bool:
    metadata = getattr(env, "metadata", None) or {}
    return metadata.get("render_view", "topdown") != "topdown"


def _collect(env) -> None:
    owner = id(env)
    for key in [k for k, (o, _) in _CLIPS.items() if o == owner]:  # earlier rollouts' leftovers
        _CLIPS.pop(key, None)
    for clips in env.call("pop_render_videos"):
        if clips:  # the sub-env's first episode of this rollout
            _CLIPS[clips[0].key] = (owner, clips[0])


def install_lerobot_eval_hooks() -> bool:
    """Wrap ``lerobot.scripts.lerobot_eval.rollout`` and ``write_video`` (see the module
    docstring); idempotent. False when lerobot's eval script cannot be imported."""
    try:
        from lerobot.scripts import lerobot_eval
    except ImportError:
        return False
    if getattr(lerobot_eval.rollout, _HOOKED, False):
        return True
    rollout, write_video = lerobot_eval.rollout, lerobot_eval.write_video

    @functools.wraps(rollout)
    def rollout_with_videos(*args, **kwargs):
        env = kwargs["env"] if "env" in kwargs else args[0]
        if kwargs.get("render_callback") is None or not _records_videos(env):
            return rollout(*args, **kwargs)
        env.call("pop_render_videos")  # nothing left over from before this rollout
        env.call("limit_render_videos", 1)  # an auto-reset episode after the first is not recorded
        try:
            return rollout(*args, **kwargs)
        finally:
            _collect(env)
            env.call("limit_render_videos", None)

    @functools.wraps(write_video)
    def write_video_or_clip(video_path, stacked_frames, fps):
        if len(stacked_frames):
            entry = _CLIPS.pop(frame_key(stacked_frames[0]), None)
            if entry is not None:
                entry[1].save(video_path)
                return
        return write_video(video_path, stacked_frames, fps)

    setattr(rollout_with_videos, _HOOKED, True)
    setattr(write_video_or_clip, _HOOKED, True)
    lerobot_eval.rollout = rollout_with_videos
    lerobot_eval.write_video = write_video_or_clip
    return True


__all__ = [
    "RENDER_VIEWS",
    "VIDEO_FPS",
    "EpisodeClip",
    "EpisodeVideo",
    "check_render_args",
    "frame_key",
    "install_lerobot_eval_hooks",
]
