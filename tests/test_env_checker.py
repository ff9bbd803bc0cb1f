"""Every registered Ravens id passes gymnasium's own env checker, under its versioned id, and the
unversioned name stays an alias of the latest version."""

import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

from lerobot_transporter.envs import ENV_VERSION, TASKS, gym_id

#: check_env's advice that does not apply here: the action is a pair of world poses in metres
#: and quaternions (not a normalised control signal) and heights have no upper bound.
UNBOUNDED = ("is probably too low", "is probably too high", "symmetric and normalized space")


def test_every_task_is_registered_versioned_with_its_time_limit():
    for task, cls in TASKS.items():
        spec = gym.spec(gym_id(task))
        assert spec.id == f"ravens/{task}-v{ENV_VERSION}" and spec.version == ENV_VERSION
        assert spec.max_episode_steps == cls.max_steps


def test_the_unversioned_name_is_an_alias_of_the_latest_version():
    with pytest.warns(UserWarning, match="latest versioned environment `ravens/block-insertion-v1`"):
        env = gym.make("ravens/block-insertion", heightmap_source="orthographic")
    try:
        assert env.spec.id == "ravens/block-insertion-v1"
    finally:
        env.close()


@pytest.mark.parametrize("task", sorted(TASKS))
def test_gymnasium_check_env(task):
    """Spaces hold what reset and step return, reset(seed) is deterministic, and step takes a
    sample of the action space (a random pose pair: mostly a refused no-op, still a valid step)."""
    env = gym.make(gym_id(task), heightmap_source="orthographic")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped, skip_render_check=True)
    finally:
        env.close()
    other = [str(w.message) for w in caught if not any(u in str(w.message) for u in UNBOUNDED)]
    assert other == []
