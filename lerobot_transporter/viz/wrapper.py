"""Rerun logging during evaluation (``lerobot-eval`` or any gymnasium loop), off by default.

``RerunLoggingWrapper`` logs every decision step of the env it wraps (observation, executed
action, reward, success and, when it has a policy, the policy's pick / place Q-maps) through
``QMapLogger`` (entity paths in ``rerun_log``). The recording opens lazily at the first
``reset``, so a wrapper that never runs writes nothing.

Switching it on without touching LeRobot's scripts: the env factory ``make_ravens_env`` (the
gymnasium entry point of the ``ravens/<task>`` ids) returns the bare ``RavensEnv`` unless the
environment variable ``LEROBOT_TRANSPORTER_RERUN`` is set (then nothing but one ``os.environ``
lookup is spent, and rerun is never imported):

* ``LEROBOT_TRANSPORTER_RERUN=outputs/viz/`` (a directory, or any value not ending in
  ``.rrd``): one ``<task>-<pid>-<k>.rrd`` per env (safe with LeRobot's async vector envs,
  which build envs in several processes);
* ``LEROBOT_TRANSPORTER_RERUN=run.rrd``: that file (``{task}`` and ``{pid}`` are formatted);
* ``LEROBOT_TRANSPORTER_RERUN=spawn`` / ``serve``: a viewer / a gRPC server + web viewer.
* ``LEROBOT_TRANSPORTER_RERUN_POLICY=<checkpoint dir or Hub id>``: also log the Q-maps of
  that policy (loaded once more inside the wrapper; the env cannot see the evaluated policy's
  tensors, so it recomputes them: one extra forward pass per step, only when on).

Example::

    LEROBOT_TRANSPORTER_RERUN=outputs/eval_viz/ \\
    LEROBOT_TRANSPORTER_RERUN_POLICY=outputs/train/checkpoints/last/pretrained_model \\
    lerobot-eval --policy.path=outputs/train/checkpoints/last/pretrained_model \\
        --env.type=ravens --env.task=block-insertion --eval.n_episodes=2
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import gymnasium as gym

ENV_VAR = "LEROBOT_TRANSPORTER_RERUN"
POLICY_ENV_VAR = "LEROBOT_TRANSPORTER_RERUN_POLICY"
_counter = itertools.count()


def make_ravens_env(**kwargs):
    """Gymnasium entry point: ``RavensEnv(**kwargs)``, wrapped for rerun when switched on."""
    from ..envs.gym_env import RavensEnv

    return maybe_wrap(RavensEnv(**kwargs))


def maybe_wrap(env: gym.Env) -> gym.Env:
    """``env`` itself unless ``LEROBOT_TRANSPORTER_RERUN`` is set."""
    target = os.environ.get(ENV_VAR, "").strip()
    if not target:
        return env
    return RerunLoggingWrapper(env, target=target, policy=os.environ.get(POLICY_ENV_VAR, "").strip() or None)


def load_policy(path_or_id: str, device: str = "cpu"):
    """A ``TransporterPolicy`` from a local checkpoint directory or a Hub id (via
    ``TransporterPolicy.from_pretrained``, i.e. huggingface_hub), in eval mode."""
    from ..policy.modeling_transporter import TransporterPolicy

    policy = TransporterPolicy.from_pretrained(str(path_or_id))
    policy.to(device)
    policy.eval()
    return policy


def split_observation(obs: dict):
    """Env observation -> (colour (H, W, 3) uint8, height (H, W) mm, cameras, depths)."""
    from .. import schema

    pixels = obs[schema.OBS_PIXELS]
    color = pixels[schema.OBS_COLOR]
    cameras = {c: pixels[schema.camera_color_key(c)] for c in schema.CAMERA_NAMES
               if schema.camera_color_key(c) in pixels}
    depths = {c: obs[schema.camera_depth_key(c)] for c in schema.CAMERA_NAMES if schema.camera_depth_key(c) in obs}
    return color, obs[schema.OBS_HEIGHTMAP], cameras, depths


def _resolve_target(target: str, task: str):
    """-> (mode, path or None)."""
    if target in ("spawn", "serve", "auto"):
        return target, None
    if target.endswith(".rrd"):
        return "save", Path(target.format(task=task, pid=os.getpid()))
    return "save", Path(target) / f"{task}-{os.getpid()}-{next(_counter)}.rrd"


class RerunLoggingWrapper(gym.Wrapper):
    """Logs each ``step`` of a Ravens env to rerun (see module docstring).

    Args:
        env: a ``RavensEnv`` (possibly wrapped).
        target: ``spawn``, ``serve``, a ``.rrd`` path or a directory; ignored if ``logger``.
        logger: an open ``QMapLogger`` to log into (the wrapper then does not close it).
        policy: a ``TransporterPolicy``, or a checkpoint path / Hub id, for Q-maps.
        log_volume: also log the full (n, H, W) place volume (big).
    """

    def __init__(self, env: gym.Env, target: str | None = None, logger=None, policy=None,
                 log_volume: bool = False):
        super().__init__(env)
        self._target = target
        self._logger = logger
        self._own_logger = logger is None
        self._policy = policy
        self._log_volume = log_volume
        self._obs = None
        self._next_qmaps = None

    @property
    def logger(self):
        if self._logger is None:
            from .rerun_log import QMapLogger

            task = getattr(self.env.unwrapped, "task", "ravens")
            from .rerun_log import resolve_mode

            mode, path = _resolve_target(self._target or "auto", str(task))
            mode = resolve_mode(mode)
            if mode == "save" and path is None:
                path = Path("outputs/viz") / f"{task}-{os.getpid()}-{next(_counter)}.rrd"
            self._logger = QMapLogger.open(mode, path, log_volume=self._log_volume)
        return self._logger

    @property
    def policy(self):
        if isinstance(self._policy, (str, os.PathLike)):
            self._policy = load_policy(self._policy)
        return self._policy

    def set_next_qmaps(self, qmaps) -> None:
        """Q-maps already computed by the caller for the current observation (used by the
        next ``step`` instead of recomputing them)."""
        self._next_qmaps = qmaps

    def _log_pending_final(self) -> None:
        if self._obs is not None:
            color, height, cams, depths = split_observation(self._obs)
            self.logger.log_step(color, height, cameras=cams, depths=depths)
            self._obs = None

    def reset(self, *, seed=None, options=None):
        self._log_pending_final()
        obs, info = self.env.reset(seed=seed, options=options)
        u = self.env.unwrapped
        self.logger.begin_episode(f"task {getattr(u, 'task', '?')} seed {info.get('episode_seed', seed)}")
        self._obs = obs
        self._next_qmaps = None
        return obs, info

    def step(self, action):
        color, height, cams, depths = split_observation(self._obs) if self._obs is not None else (None,) * 4
        qmaps, self._next_qmaps = self._next_qmaps, None
        if qmaps is None and color is not None and self.policy is not None:
            from .qmaps import compute_qmaps_single

            qmaps = compute_qmaps_single(self.policy, color, height)
        obs, reward, terminated, truncated, info = self.env.step(action)
        if color is not None:
            self.logger.log_step(color, height, action=action, qmaps=qmaps, cameras=cams, depths=depths,
                                 reward=reward, success=bool(info.get("is_success", False)))
        self._obs = obs
        if terminated or truncated:
            self.logger.text(f"episode {self.logger.episode} ended: total reward {info.get('total_reward', '?')}, "
                             f"success {bool(info.get('is_success', False))}")
            self._log_pending_final()
        return obs, reward, terminated, truncated, info

    def close(self):
        try:
            self._log_pending_final()
        finally:
            if self._logger is not None and self._own_logger:
                self._logger.close()
                self._logger = None
            super().close()
