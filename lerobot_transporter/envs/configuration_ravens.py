"""LeRobot env config ``ravens``: ``--env.type=ravens --env.task=<task>``, and one preset per
task named like its ready config: ``--env.type=ravens_kitting`` is ``--env.type=ravens
--env.task=assembling-kits`` (``TASK_ENV_TYPES``).

Importing this module registers the env type with LeRobot (it imports lerobot, hence torch;
the plugin package ``lerobot_policy_transporter`` imports it at discovery time).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig

from .. import schema
from ..schema import SPLITS
from . import GYM_NAMESPACE, TASK_SHORT_NAMES, TASKS, get_task_class, gym_id, register_envs
from .gym_env import HEIGHTMAP_SOURCES, RENDER_FPS
from .tasks.base import EPISODE_ENDS, resolve_split
from .video import VIDEO_FPS, check_render_args, install_lerobot_eval_hooks


def _features() -> dict[str, PolicyFeature]:
    return {
        schema.FEATURE_ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(schema.ACTION_DIM,)),
        "pixels/color": PolicyFeature(type=FeatureType.VISUAL, shape=(*schema.HEIGHTMAP_SHAPE, 3)),
        schema.OBS_HEIGHTMAP: PolicyFeature(type=FeatureType.STATE, shape=schema.HEIGHTMAP_SHAPE),
        schema.OBS_AGENT_POS: PolicyFeature(type=FeatureType.STATE, shape=(schema.STATE_DIM,)),
    }


def _features_map() -> dict[str, str]:
    return {
        schema.FEATURE_ACTION: schema.FEATURE_ACTION,
        "pixels/color": schema.FEATURE_COLOR,
        schema.OBS_HEIGHTMAP: schema.FEATURE_HEIGHTMAP,
        schema.OBS_AGENT_POS: schema.FEATURE_STATE,
    }


@EnvConfig.register_subclass("ravens")
@dataclass
class RavensEnvConfig(EnvConfig):
    """A Ravens task in PyBullet.

    Fields:
        task: task name (``--env.task``), one of ``lerobot_transporter.envs.TASKS``.
        fps: frames per second written to videos; one frame per primitive.
        episode_length: step limit; None uses the task's own ``max_steps``.
        heightmap_source: ``cameras`` (three RGB-D cameras fused, as the paper) or
            ``orthographic`` (one top-down orthographic render, faster).
        include_cameras: also return raw 640x480 camera colour/depth images.
        include_state: also return the ground-truth object state as
            ``observation.environment_state`` (``schema`` "Environment state"; the input of the
            GT-State baselines, docs/baselines.md).
        camera_noise: Gaussian camera noise (colour sigma 3, depth sigma 3 mm).
        split: object split (``train``/``val``/``test``, ``--env.split``), e.g. assembling-kits
            test shapes.
        render_mode: ``rgb_array`` (the fused colour map as video frame).
        render_view: what the eval videos show: ``topdown`` (the colour map, one frame per
            primitive, at ``fps``) or a Ravens camera, ``front`` / ``left`` / ``right``
            (640x480, the arm at work: frames captured during each primitive at
            ``render_fps``; costs camera renders only in the episodes LeRobot renders).
        render_fps: capture rate of a camera ``render_view``, frames per simulated second
            (24: one frame every 20 simulation steps; must divide 480).
        episode_end: ``full`` (an episode ends when the task is solved or at its step limit) or
            ``ravens`` (``--env.episode_end=ravens``: also where the Ravens repository ends it
            earlier, which only palletizing-boxes does: after the first action that follows its
            last box's spawn; the protocol of the paper's palletizing numbers).
        mode: deprecated alias of ``split`` (``--env.mode``, and the field of configs saved
            before the rename): warns, and sets ``split``.
    """

    task: str | None = "block-insertion"
    fps: int = RENDER_FPS
    episode_length: int | None = None
    heightmap_source: str = "cameras"
    include_cameras: bool = False
    include_state: bool = False
    camera_noise: bool = False
    split: str = "test"
    render_mode: str = "rgb_array"
    render_view: str = "topdown"
    render_fps: int = VIDEO_FPS
    episode_end: str = "full"
    features: dict[str, PolicyFeature] = field(default_factory=_features)
    features_map: dict[str, str] = field(default_factory=_features_map)
    mode: str | None = None  # deprecated alias of split

    def __post_init__(self):
        if self.task is None:
            raise ValueError(f"env.task: expected one of: {', '.join(sorted(TASKS))}")
        get_task_class(self.task)  # clear error listing valid names
        if self.heightmap_source not in HEIGHTMAP_SOURCES:
            raise ValueError(
                f"env.heightmap_source: expected one of {HEIGHTMAP_SOURCES}, got {self.heightmap_source!r}"
            )
        check_render_args(self.render_view, self.render_fps)
        self.split = resolve_split(self.split, self.mode, "test", "env")
        self.mode = None  # saved configs carry split only
        if self.split not in SPLITS:
            raise ValueError(f"env.split: expected one of {SPLITS}, got {self.split!r}")
        if self.episode_end not in EPISODE_ENDS:
            raise ValueError(f"env.episode_end: expected one of {EPISODE_ENDS}, got {self.episode_end!r}")
        if self.episode_length is not None and self.episode_length < 1:
            raise ValueError(f"env.episode_length: expected a positive number of steps, got {self.episode_length}")
        if self.include_state:
            from .state import task_env_state_dim

            self.features[schema.OBS_ENV_STATE] = PolicyFeature(type=FeatureType.ENV,
                                                                shape=(task_env_state_dim(self.task),))
            self.features_map[schema.OBS_ENV_STATE] = schema.FEATURE_ENV_STATE
        register_envs()

    def create_envs(self, n_envs: int, use_async_envs: bool = False):
        """LeRobot's default vector envs; with a camera ``render_view``, also the eval hooks
        that write each episode's camera video (``envs/video.py``)."""
        envs = super().create_envs(n_envs=n_envs, use_async_envs=use_async_envs)
        if self.render_view != "topdown":
            install_lerobot_eval_hooks()
        return envs

    @property
    def package_name(self) -> str:
        return "lerobot_transporter.envs"

    @property
    def gym_id(self) -> str:
        return gym_id(self.task)

    @property
    def gym_kwargs(self) -> dict:
        return {
            "render_mode": self.render_mode,
            "render_view": self.render_view,
            "render_fps": self.render_fps,
            "max_episode_steps": self.episode_length,
            "heightmap_source": self.heightmap_source,
            "include_cameras": self.include_cameras,
            "include_state": self.include_state,
            "camera_noise": self.camera_noise,
            "split": self.split,
            "episode_end": self.episode_end,
        }


#: LeRobot env type of each task's preset: ``ravens_<short name>`` (``TASK_SHORT_NAMES``), the
#: name of its config file in configs/.
TASK_ENV_TYPES = {task: f"ravens_{name}" for task, name in TASK_SHORT_NAMES.items()}


def _preset(preset_task: str, type_name: str) -> type[RavensEnvConfig]:
    """``RavensEnvConfig`` with the task fixed to ``preset_task``, registered as LeRobot env type
    ``type_name``."""

    @dataclass
    class Preset(RavensEnvConfig):
        task: str | None = preset_task

        def __post_init__(self):
            if self.task != preset_task:
                other = TASK_ENV_TYPES.get(self.task)
                raise ValueError(f"env.task: --env.type={type_name} is the {preset_task!r} task, got {self.task!r}; "
                                 f"for another task use " + (f"--env.type={other}" if other else
                                                             "--env.type=ravens --env.task=<task>"))
            super().__post_init__()

    Preset.__name__ = Preset.__qualname__ = "Ravens" + "".join(w.title() for w in type_name.split("_")[1:]) + "EnvConfig"
    Preset.__doc__ = (f"The ``ravens`` env preset to the {preset_task} task: ``--env.type={type_name}`` is "
                      f"``--env.type=ravens --env.task={preset_task}``; every other field as ``RavensEnvConfig``.")
    return EnvConfig.register_subclass(type_name)(Preset)


TASK_ENV_CONFIGS = {task: _preset(task, name) for task, name in TASK_ENV_TYPES.items()}

__all__ = ["RavensEnvConfig", "GYM_NAMESPACE", "TASK_ENV_TYPES", "TASK_ENV_CONFIGS"]
