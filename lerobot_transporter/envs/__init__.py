"""Ravens in PyBullet: simulator core, tasks and the gymnasium env.

Importing this package registers one versioned gymnasium id per task,
``ravens/<task>-v<ENV_VERSION>`` (for example ``ravens/block-insertion-v1``), with the task's
``max_steps`` as the ``TimeLimit``. The unversioned name (``ravens/block-insertion``) stays an
alias: gymnasium resolves it to the latest version (and says so in a warning). It imports
neither pybullet nor torch; the simulator loads when an env is built::

    import gymnasium as gym
    import lerobot_transporter.envs  # registers the ids
    env = gym.make("ravens/block-insertion-v1")

Version history (every task):

* v1: the first release: the tasks, oracles and rewards of the Ravens repository
  (google-research/ravens, ``ravens/tasks/*.py``) in this project's simulator.
"""

from __future__ import annotations

import gymnasium as gym

from .tasks import TASKS, get_task_class

GYM_NAMESPACE = "ravens"
#: Version of every registered id (``ravens/<task>-v1``); bump it when a task's dynamics,
#: observations, rewards or episode end change in a way that changes scores.
ENV_VERSION = 1
#: The env factory: a RavensEnv, wrapped for rerun logging only when LEROBOT_TRANSPORTER_RERUN is set.
ENTRY_POINT = "lerobot_transporter.viz.wrapper:make_ravens_env"


#: Short name of each task, as in the paper's figures: its ready lerobot-train config is
#: ``configs/ravens_<name>.json`` and its LeRobot env preset ``--env.type=ravens_<name>``.
TASK_SHORT_NAMES = {
    "align-box-corner": "align_box_corner",
    "assembling-kits": "kitting",
    "block-insertion": "block_insertion",
    "block-insertion-sixdof": "block_insertion_sixdof",
    "block-insertion-translation": "block_insertion_translation",
    "manipulating-rope": "rope",
    "packing-boxes": "packing",
    "palletizing-boxes": "palletizing",
    "place-red-in-green": "place_red_in_green",
    "stack-block-pyramid": "stack_block_pyramid",
    "sweeping-piles": "sweeping",
    "towers-of-hanoi": "towers_of_hanoi",
}


def gym_id(task: str) -> str:
    """The gymnasium id of a task: ``ravens/<task>-v<ENV_VERSION>``."""
    return f"{GYM_NAMESPACE}/{task}-v{ENV_VERSION}"


def register_envs() -> None:
    """Register every task with gymnasium (idempotent)."""
    for name, cls in TASKS.items():
        env_id = gym_id(name)
        if env_id in gym.registry:
            continue
        gym.register(id=env_id, entry_point=ENTRY_POINT, max_episode_steps=cls.max_steps, kwargs={"task": name})


register_envs()

__all__ = ["TASKS", "TASK_SHORT_NAMES", "get_task_class", "gym_id", "register_envs", "GYM_NAMESPACE", "ENV_VERSION"]
