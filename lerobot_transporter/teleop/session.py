"""The teleoperation episode state machine, testable without a browser or a web server.

One ``TeleopSession`` owns one live Ravens env and one ``DemoWriter`` (the same writer the
oracle recorder uses, so teleop episodes have exactly the oracle schema and its commit
protocol). The web server (``server.py``) only translates HTTP requests into calls here.

States of the open episode
--------------------------
``ready``     waiting for a pick click (push tasks: the push start)
``holding``   a pick pixel is chosen; the next click places (push: the push end)
``finished``  the env terminated (task solved) or hit its step limit; only undo/save/discard
``saved``     the episode was committed to the dataset; only ``next``

Actions (pixels are heightmap ``(row, col)``; row along +y, col along +x)
------------------------------------------------------------------------
* pick-and-place: pick = ``pix_to_xyz(pick pixel, height)`` with the identity quaternion,
  place = the place pixel's x, y with ``quat_from_yaw(yaw)``: the yaw the operator turned
  the crop by (identity pick quaternion and place yaw, as the oracle and the Transporter
  policy). Place z = height at the place pixel + the held object's height (pick z minus the
  lowest point of the 64 px crop around the pick): the tool height at which the object
  touches down, as the oracle's place pose. The bare height at the place pixel (0 over the
  block-insertion fixture's hole) is too low: ``pick_place`` descends fast until 5 cm above
  the expected z and then knocks the block over on some seeds; a higher z only descends
  slowly for longer. z never changes what a Transporter learns (pixels and yaw).
* push (sweeping): start = ``pix_to_xyz(start pixel, height)``, end = the end pixel at the
  start's z, both identity quaternions (the push primitive orients the spatula along the
  push; the oracle does the same).

Undo
----
``undo`` drops the last step and rebuilds the simulator state by ``reset(seed)`` and replaying
the kept actions: the env is deterministic per seed (every limit is a simulation-step budget),
so the replayed state is the state before the undone step. The kept observations are those
recorded the first time; the replay is checked against them (colour map equal) and a
mismatch is reported in the message.

Seeds
-----
Teleop episodes use seeds ``TELEOP_FIRST_SEED + i`` (5_000_000, 5_000_001, ...; below
``TELEOP_SEED_END``), disjoint from the oracle recorder's (train 1_000_000 + 2i, val
2_000_001 + 2i, test 3_000_001 + 2i, all below 3_800_001) and from ``lerobot-eval``'s
(1000, 1001, ...). Each started episode takes a new seed (a discarded or lost episode's seed
is not reused); the next index is kept in the dataset manifest's ``progress``
(``teleop_next_seed_index``, committed when the episode starts) and is also derived from the
teleop seeds already in the dataset, so a restarted server never repeats a seed.

Interruption safety
-------------------
``save`` commits the episode at once (``DemoWriter.commit``: atomic, a plain LeRobotDataset
never sees a partial file). Nothing else is written while an episode is open, so a closed
browser or a killed server loses at most the open episode; the next ``DemoWriter.open``
repairs a commit killed half-way.
"""

from __future__ import annotations

import itertools
import math
import secrets
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import schema
from ..datasets.writer import COMPAT_KEYS  # identity keys that must agree to share a dataset
from ..geometry import pix_to_xyz, quat_from_yaw

TELEOP_FIRST_SEED = 5_000_000
TELEOP_SEED_END = 6_000_000
PROGRESS_KEY = "teleop_next_seed_index"
#: A pick on a pixel lower than this (mm above the table) is refused: nothing to pick there.
MIN_PICK_HEIGHT_MM = 2.0
ROTATION_STEP_DEG = 10.0
#: Side of the crop drawn around the pick (the Transporter's crop), heightmap pixels.
CROP_PX = 64

_token_counter = itertools.count()


class TeleopError(Exception):
    """A request the session refuses; ``message`` is shown to the operator as is.

    ``status``: the HTTP status the server answers with (400 bad input, 409 wrong state).
    ``code``: a short machine-readable reason (``stale`` = the page talks about an episode
    this server does not hold, e.g. after a server restart).
    """

    def __init__(self, message: str, status: int = 409, code: str = "refused"):
        super().__init__(message)
        self.message = message
        self.status = status
        self.code = code


@dataclass
class StepRecord:
    action: np.ndarray
    reward: float
    observation: dict
    info: dict
    pixels: dict  # what the operator clicked: pick/place (row, col) and yaw in degrees


def teleop_identity(task: str, description: str, heightmap_source: str, include_cameras: bool, split: str) -> dict:
    """The manifest identity of a dataset created by the teleop recorder (the split under the
    stored key ``seed_split``, as the oracle recorder's)."""
    return {
        "task": task,
        "task_description": description,
        "heightmap_source": heightmap_source,
        "include_cameras": bool(include_cameras),
        "seed_split": split,
        "first_seed": TELEOP_FIRST_SEED,
        "seed_step": 1,
        "source": "teleop",
    }


def resolve_identity(root: Path, wanted: dict) -> dict:
    """The identity to open ``root`` with: ``wanted`` for a new dataset; for an existing one
    (oracle or teleop) its own identity when the frame-defining keys (``COMPAT_KEYS``) agree,
    so that teleop episodes append to an oracle dataset of the same task and settings.

    Raises ``RecordingRefused`` naming the differing settings otherwise.
    """
    from ..datasets.writer import RecordingRefused, read_manifest

    manifest = read_manifest(root) if Path(root).is_dir() else None
    if manifest is None:
        return dict(wanted)
    have = manifest.get("identity", {})
    diffs = [f"  {k}: existing {have.get(k)!r} != requested {wanted.get(k)!r}" for k in COMPAT_KEYS if have.get(k) != wanted.get(k)]
    if diffs:
        raise RecordingRefused(
            f"root {root} holds a dataset recorded with different settings:\n" + "\n".join(diffs)
            + "\nChoose the same --task/--heightmap-source/--include-cameras, another --root, or --overwrite."
        )
    return dict(have)


class TeleopSession:
    """One operator's recording session: a live env, the open episode and the dataset writer.

    Args:
        task: Ravens task name.
        root: dataset directory (created, or appended to; an oracle dataset of the same task,
            ``heightmap_source`` and ``include_cameras`` is accepted).
        repo_id: dataset repo id.
        operator: operator id stored in every episode (``ravens/operator``).
        heightmap_source, include_cameras: as for ``ravens-record`` (must match an existing
            dataset).
        split: env object split (``train``/``val``/``test``); stored as the episode's split.
        overwrite: replace an existing dataset recorded with other settings.
        mode: deprecated alias of ``split`` (warns).
    """

    def __init__(
        self,
        task: str,
        root: str | Path,
        repo_id: str,
        operator: str,
        *,
        heightmap_source: str = "cameras",
        include_cameras: bool = False,
        split: str = "train",
        overwrite: bool = False,
        command: str | None = None,
        mode: str | None = None,
    ):
        import gymnasium as gym

        from ..datasets.features import build_features
        from ..datasets.recorder import task_info
        from ..datasets.writer import DemoWriter, RecordingRefused
        from ..envs import TASKS, gym_id
        from ..envs.tasks.base import resolve_split

        split = resolve_split(split, mode, "train", "TeleopSession")
        if task not in TASKS:
            raise RecordingRefused(f"unknown task {task!r}; one of: {', '.join(TASKS)}")
        if split not in schema.SPLITS:
            raise RecordingRefused(f"split must be one of {schema.SPLITS}, got {split!r}")
        if not str(operator).strip():
            raise RecordingRefused("an operator id is required (--operator)")
        description, max_objects = task_info(task)
        self.task = task
        self.description = description
        self.max_objects = max_objects
        self.operator = str(operator).strip()
        self.split = split
        self.include_cameras = bool(include_cameras)
        self.heightmap_source = heightmap_source
        self.features = build_features(max_objects, include_cameras)
        root = Path(root).expanduser().absolute()
        wanted = teleop_identity(task, description, heightmap_source, include_cameras, split)
        identity = wanted if overwrite else resolve_identity(root, wanted)
        self.writer = DemoWriter.open(root, repo_id, self.features, identity, overwrite=overwrite, command=command)
        self.root = self.writer.root
        self.env = gym.make(
            gym_id(task), heightmap_source=heightmap_source, include_cameras=include_cameras, split=split
        )
        self.primitive = self.env.unwrapped.ravens_task.primitive
        self.max_steps = int(self.env.spec.max_episode_steps)
        #: Changes with every server process: a page holding another token talks to a
        #: previous server (restarted mid-episode).
        self.server_token = f"{secrets.token_hex(4)}{next(_token_counter)}"
        self.saved_this_run = 0
        self.message = ""
        self._episode_counter = 0
        self._start_episode()

    # ---------------------------------------------------------------- seeds
    def _next_seed_index(self) -> int:
        idx = int(self.writer.progress.get(PROGRESS_KEY, 0))
        for ep in self.writer.episodes:
            seed = int(ep.get("ravens/seed", -1))
            if ep.get("ravens/source") == "teleop" and TELEOP_FIRST_SEED <= seed < TELEOP_SEED_END:
                idx = max(idx, seed - TELEOP_FIRST_SEED + 1)
        return idx

    def _start_episode(self) -> None:
        idx = self._next_seed_index()
        seed = TELEOP_FIRST_SEED + idx
        if seed >= TELEOP_SEED_END:
            raise TeleopError("the teleop seed range is exhausted", status=409)
        # the seed is taken as soon as the episode starts (manifest only, no episode data)
        self.writer.commit(progress={**self.writer.progress, PROGRESS_KEY: idx + 1})
        self.seed = seed
        self._episode_counter += 1
        self.episode_id = f"{self.server_token}-{self._episode_counter}"
        self.steps: list[StepRecord] = []
        self.holding: tuple[int, int] | None = None
        self.saved = False
        self.version = 0
        obs, info = self.env.reset(seed=seed)
        self.reset_observation, self.reset_info = obs, info
        self.done = False
        self.message = f"episode {self._episode_counter} of this session (seed {seed}): " + (
            "click the push start" if self.primitive == "push" else "click an object to pick it"
        )

    # ---------------------------------------------------------------- views
    @property
    def observation(self) -> dict:
        return self.steps[-1].observation if self.steps else self.reset_observation

    @property
    def info(self) -> dict:
        return self.steps[-1].info if self.steps else self.reset_info

    @property
    def phase(self) -> str:
        if self.saved:
            return "saved"
        if self.done:
            return "finished"
        return "holding" if self.holding is not None else "ready"

    def state(self) -> dict[str, Any]:
        """Everything the page shows, JSON-able."""
        info = self.info
        return {
            "server": self.server_token,
            "episode": self.episode_id,
            "version": self.version,
            "task": self.task,
            "goal": self.description,
            "primitive": self.primitive,
            "operator": self.operator,
            "seed": self.seed,
            "phase": self.phase,
            "holding": list(self.holding) if self.holding is not None else None,
            "steps": len(self.steps),
            "max_steps": self.max_steps,
            "rewards": [round(s.reward, 4) for s in self.steps],
            "total_reward": float(info["total_reward"]),
            "success": bool(info["is_success"]),
            "saved_this_run": self.saved_this_run,
            "dataset_episodes": self.writer.num_episodes,
            "root": str(self.root),
            "message": self.message,
            "heightmap_shape": list(schema.HEIGHTMAP_SHAPE),
            "rotation_step_deg": ROTATION_STEP_DEG,
            "crop_px": CROP_PX,
            "history": [s.pixels for s in self.steps],
        }

    def image(self, kind: str) -> np.ndarray:
        """The current observation as an RGB uint8 image: ``color`` or ``height`` (colour-mapped)."""
        obs = self.observation
        if kind == "color":
            return np.asarray(obs[schema.OBS_PIXELS][schema.OBS_COLOR], np.uint8)
        if kind == "height":
            return height_image(np.asarray(obs[schema.OBS_HEIGHTMAP], np.float32))
        raise TeleopError(f"unknown image {kind!r}; expected 'color' or 'height'", status=404, code="not_found")

    # ---------------------------------------------------------------- checks
    def check_episode(self, episode: str | None) -> None:
        """Refuse a request about another episode than the open one (stale page)."""
        if episode is not None and episode != self.episode_id:
            same_server = str(episode).split("-")[0] == self.server_token
            why = (
                "that episode is no longer open here (it was saved, discarded or replaced in another tab)"
                if same_server
                else "the server was restarted: the episode that was open in this page is lost (saved episodes are safe)"
            )
            raise TeleopError(f"{why}; now showing episode seed {self.seed}", status=409, code="stale")

    @staticmethod
    def _pixel(row, col, what: str) -> tuple[int, int]:
        try:
            r, c = float(row), float(col)
        except (TypeError, ValueError):
            raise TeleopError(
                f"{what}: row and col must be numbers, got {row!r}, {col!r}", status=400, code="bad_input"
            ) from None
        if not (math.isfinite(r) and math.isfinite(c)):
            raise TeleopError(f"{what}: row and col must be finite numbers", status=400, code="bad_input")
        r, c = int(math.floor(r)), int(math.floor(c))
        rows, cols = schema.HEIGHTMAP_SHAPE
        if not (0 <= r < rows and 0 <= c < cols):
            raise TeleopError(
                f"{what}: pixel (row {r}, col {c}) is outside the workspace (rows 0..{rows - 1}, cols 0..{cols - 1}); "
                "click inside the scene",
                status=400,
                code="outside",
            )
        return r, c

    def _require_open(self, what: str) -> None:
        if self.saved:
            raise TeleopError(f"{what}: this episode is saved; press 'next episode' to record another")
        if self.done:
            raise TeleopError(
                f"{what}: the episode is finished ({len(self.steps)} steps, total reward "
                f"{self.info['total_reward']:.2f}); save it, undo the last step or discard it"
            )

    def _height_m(self) -> np.ndarray:
        return schema.obs_to_height(self.observation[schema.OBS_HEIGHTMAP])

    # ---------------------------------------------------------------- operations
    def pick(self, row, col) -> None:
        """Choose the pick pixel (push tasks: the push start)."""
        self._require_open("pick")
        if self.holding is not None:
            raise TeleopError(
                "already holding: click to place (or press Esc / 'cancel pick' to drop the pick) before picking again"
            )
        r, c = self._pixel(row, col, "pick")
        if self.primitive != "push":
            h_mm = float(self.observation[schema.OBS_HEIGHTMAP][r, c])
            if h_mm < MIN_PICK_HEIGHT_MM:
                raise TeleopError(
                    f"nothing to pick at (row {r}, col {c}): that is the bare table ({h_mm:.1f} mm); click an object",
                    status=400,
                    code="empty",
                )
        self.holding = (r, c)
        self.version += 1
        self.message = "push start chosen: click the push end" if self.primitive == "push" else (
            "picked: move the crop to the target, rotate with the wheel or Q/E, click to place (Esc cancels)"
        )

    def cancel_pick(self) -> None:
        if self.holding is None:
            raise TeleopError("nothing to cancel: no pick is held")
        self.holding = None
        self.version += 1
        self.message = "pick cancelled"

    def action_for(self, pick_px: tuple[int, int], place_px: tuple[int, int], yaw_deg: float) -> np.ndarray:
        """The env action (14 float32) for the clicked pixels, from the current height map."""
        height = self._height_m()
        p0 = pix_to_xyz(pick_px, height)
        if self.primitive == "push":
            p1 = pix_to_xyz(place_px, 0.0)
            p1[2] = p0[2]
            q1 = np.array([0.0, 0.0, 0.0, 1.0])
        else:
            p1 = pix_to_xyz(place_px, height)
            p1[2] += held_object_height(height, pick_px)
            q1 = quat_from_yaw(math.radians(yaw_deg))
        q0 = np.array([0.0, 0.0, 0.0, 1.0])
        return schema.encode_action(schema.Pose(p0, q0), schema.Pose(p1, q1))

    def place(self, row, col, yaw_deg=0.0) -> dict:
        """Place at the pixel with the crop turned by ``yaw_deg`` (push: the push end): runs one
        env step. Returns the step's reward and info summary."""
        self._require_open("place")
        if self.holding is None:
            raise TeleopError("place: nothing is held; click an object to pick it first")
        r, c = self._pixel(row, col, "place")
        try:
            yaw = float(yaw_deg)
        except (TypeError, ValueError):
            raise TeleopError(
                f"place: yaw must be a number of degrees, got {yaw_deg!r}", status=400, code="bad_input"
            ) from None
        if not math.isfinite(yaw):
            raise TeleopError("place: yaw must be finite", status=400, code="bad_input")
        yaw = (yaw + 180.0) % 360.0 - 180.0
        pick_px = self.holding
        if self.primitive == "push" and pick_px == (r, c):
            raise TeleopError("push: the end is the start; click another point for the push end", status=400, code="bad_input")
        action = self.action_for(pick_px, (r, c), yaw)
        obs, reward, terminated, truncated, info = self.env.step(action)
        pixels = {"pick": list(pick_px), "place": [r, c], "yaw_deg": yaw}
        self.steps.append(StepRecord(np.asarray(action, np.float32), float(reward), obs, info, pixels))
        self.holding = None
        self.done = bool(terminated or truncated)
        self.version += 1
        parts = [f"step {len(self.steps)}: reward {reward:+.2f}, total {info['total_reward']:.2f}"]
        if info.get("action_error"):
            parts.append(f"refused by the env: {info['action_error']}")
        if not info.get("primitive_ok", True):
            parts.append("the motion did not complete")
        if terminated:
            parts.append("task solved: save the episode" if info["is_success"] else "episode ended")
        elif truncated:
            parts.append(f"step limit ({self.max_steps}) reached: save, undo or discard")
        self.message = "; ".join(parts)
        return {"reward": float(reward), "terminated": bool(terminated), "truncated": bool(truncated),
                "action_error": info.get("action_error", ""), "primitive_ok": bool(info.get("primitive_ok", True))}

    def undo(self) -> None:
        """Drop the last step: reset(seed) and replay the kept actions (deterministic)."""
        if self.saved:
            raise TeleopError("undo: this episode is saved; press 'next episode'")
        if self.holding is not None:
            self.holding = None
            self.version += 1
            self.message = "pick cancelled"
            return
        if not self.steps:
            raise TeleopError("undo: no step to undo")
        self.steps.pop()
        obs, _info = self.env.reset(seed=self.seed)
        mismatch = False
        for s in self.steps:
            obs, _r, _te, _tr, _i = self.env.step(s.action)
        if self.steps:
            mismatch = not np.array_equal(obs[schema.OBS_PIXELS][schema.OBS_COLOR], s.observation[schema.OBS_PIXELS][schema.OBS_COLOR])
        else:
            mismatch = not np.array_equal(obs[schema.OBS_PIXELS][schema.OBS_COLOR], self.reset_observation[schema.OBS_PIXELS][schema.OBS_COLOR])
        self.done = False
        self.version += 1
        self.message = f"undone: back to step {len(self.steps)}"
        if mismatch:
            self.message += " (warning: the replay differs from the recorded observation)"

    def discard(self) -> None:
        """Drop the open episode (nothing is written) and start the next one."""
        if self.saved:
            raise TeleopError("discard: this episode is already saved (a saved episode stays); press 'next episode'")
        n = len(self.steps)
        self._start_episode()
        self.message = f"discarded the previous episode ({n} steps). " + self.message

    def save(self) -> int:
        """Commit the open episode to the dataset; returns its episode index."""
        from ..datasets.features import episode_frames
        from ..datasets.writer import EpisodeMeta

        if self.saved:
            raise TeleopError("save: this episode is already saved; press 'next episode'")
        if self.holding is not None:
            raise TeleopError("save: a pick is held; place it or cancel it (Esc) first")
        if not self.steps:
            raise TeleopError("save: the episode has no step yet; pick and place at least once")
        observations = [self.reset_observation] + [s.observation for s in self.steps]
        infos = [self.reset_info] + [s.info for s in self.steps]
        frames = episode_frames(
            observations,
            [s.action for s in self.steps],
            [s.reward for s in self.steps],
            infos,
            self.description,
            self.max_objects,
            self.include_cameras,
        )
        total = float(self.info["total_reward"])
        meta = EpisodeMeta(seed=self.seed, split=self.split, total_reward=total, success=bool(total > 0.99),
                           source="teleop", operator=self.operator)
        t0 = time.perf_counter()
        self.writer.add_episode(frames, meta)
        try:
            self.writer.commit()
        except Exception:
            self.writer.discard_pending()
            raise
        index = self.writer.num_episodes - 1
        self.saved = True
        self.saved_this_run += 1
        self.version += 1
        self.message = (
            f"saved as episode {index} of {self.root.name} ({len(self.steps)} steps, total reward {total:.2f}, "
            f"{time.perf_counter() - t0:.1f} s); press 'next episode'"
        )
        return index

    def next_episode(self) -> None:
        """Start the next episode; refused while the open one has unsaved steps."""
        if self.steps and not self.saved:
            raise TeleopError("next: the open episode has unsaved steps; save it or discard it first")
        self._start_episode()

    def close(self) -> None:
        """Close the env; the open (unsaved) episode is dropped, saved ones are committed."""
        self.writer.close(commit=False)
        if self.env is not None:
            self.env.close()
            self.env = None


def held_object_height(height_m: np.ndarray, pick_px: tuple[int, int], crop: int = CROP_PX) -> float:
    """Estimated height (m) of the object picked at ``pick_px``: its top there minus the lowest
    point of the ``crop``-pixel square around it (the surface it stands on), >= 0."""
    r, c = pick_px
    half = crop // 2
    window = height_m[max(0, r - half): r + half, max(0, c - half): c + half]
    return max(0.0, float(height_m[r, c]) - float(window.min()))


def height_image(height_mm: np.ndarray, max_mm: float | None = None) -> np.ndarray:
    """Height map (mm) -> an RGB uint8 picture (dark = table, bright = high), for display only."""
    h = np.asarray(height_mm, np.float32)
    top = float(max_mm) if max_mm else max(20.0, float(np.percentile(h, 99.9)))
    v = np.clip(h / top, 0.0, 1.0)
    # a simple perceptual ramp (black -> blue -> yellow -> white), no matplotlib
    stops = np.array([[0, 0, 0], [40, 60, 160], [60, 170, 200], [250, 220, 60], [255, 255, 255]], np.float32)
    x = v * (len(stops) - 1)
    i = np.clip(np.floor(x).astype(int), 0, len(stops) - 2)
    f = (x - i)[..., None]
    rgb = stops[i] * (1 - f) + stops[i + 1] * f
    return np.ascontiguousarray(rgb.astype(np.uint8))


__all__ = ["TeleopSession", "TeleopError", "TELEOP_FIRST_SEED", "TELEOP_SEED_END", "resolve_identity", "teleop_identity", "height_image"]
