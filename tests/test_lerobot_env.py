"""The `ravens` env through LeRobot's own plugin discovery, config parser and env factory."""

import numpy as np
import pytest

pytest.importorskip("lerobot")

from lerobot.envs.factory import make_env, make_env_config  # noqa: E402
from lerobot.envs.utils import preprocess_observation  # noqa: E402
from lerobot.utils.import_utils import register_third_party_plugins  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def plugins():
    register_third_party_plugins()


def test_discovery_registers_env_type_without_flags():
    from lerobot.envs.configs import EnvConfig

    assert "ravens" in EnvConfig.get_known_choices()
    cfg = make_env_config("ravens", task="block-insertion")
    assert cfg.gym_id == "ravens/block-insertion-v1"
    assert cfg.features_map["pixels/color"] == "observation.images.color"


def test_cli_parsing_of_env_type_and_task():
    """`--env.type=ravens --env.task=...` as lerobot-train / lerobot-eval parse it."""
    from dataclasses import dataclass

    import draccus
    from lerobot.envs.configs import EnvConfig

    @dataclass
    class Cli:
        env: EnvConfig

    args = ["--env.type=ravens", "--env.task=block-insertion-sixdof", "--env.heightmap_source=orthographic"]
    cfg = draccus.parse(Cli, args=args).env
    assert cfg.type == "ravens" and cfg.task == "block-insertion-sixdof" and cfg.heightmap_source == "orthographic"


def test_episode_end_parses_reaches_the_env_and_names_its_values():
    """`--env.episode_end=ravens` (the paper's palletizing protocol) gets to the task."""
    from dataclasses import dataclass

    import draccus
    from lerobot.envs.configs import EnvConfig

    @dataclass
    class Cli:
        env: EnvConfig

    cfg = draccus.parse(Cli, args=["--env.type=ravens", "--env.task=palletizing-boxes",
                                   "--env.episode_end=ravens"]).env
    assert cfg.episode_end == "ravens" and cfg.gym_kwargs["episode_end"] == "ravens"
    assert make_env_config("ravens", task="palletizing-boxes").episode_end == "full"
    with pytest.raises(ValueError, match=r"env.episode_end: expected one of \('full', 'ravens'\), got 'early'"):
        make_env_config("ravens", task="palletizing-boxes", episode_end="early")


def test_unknown_task_lists_valid_names():
    with pytest.raises(ValueError, match="block-insertion"):
        make_env_config("ravens", task="stack-all-the-things")


def _oracle_rollout(vec):
    obs, info = vec.reset(seed=[1000 + i for i in range(vec.num_envs)])
    batch = preprocess_observation(obs)
    assert batch["observation.images.color"].shape == (vec.num_envs, 3, 320, 160)
    assert batch["observation.heightmap"].shape == (vec.num_envs, 320, 160)
    assert list(vec.call("task_description"))[0].startswith("insert")
    assert vec.call("_max_episode_steps")[0] == 3
    done = np.zeros(vec.num_envs, bool)
    success = np.zeros(vec.num_envs, bool)
    for _ in range(3):
        actions = np.stack(vec.call("oracle_action")).astype(np.float32)
        obs, reward, term, trunc, info = vec.step(actions)
        ok = info["final_info"]["is_success"] if "final_info" in info else info["is_success"]
        success |= np.asarray(ok, bool) & ~done
        done |= term | trunc
        if done.all():
            break
    return success


def test_lerobot_factory_builds_sync_vector_env_and_oracle_succeeds():
    cfg = make_env_config("ravens", task="block-insertion", heightmap_source="orthographic")
    envs = make_env(cfg, n_envs=2, use_async_envs=False)
    vec = envs["ravens"][0]
    try:
        assert _oracle_rollout(vec).all()
    finally:
        vec.close()


def test_lerobot_factory_builds_async_vector_env():
    cfg = make_env_config("ravens", task="block-insertion-translation", heightmap_source="orthographic")
    envs = make_env(cfg, n_envs=2, use_async_envs=True)
    vec = envs["ravens"][0]
    try:
        assert _oracle_rollout(vec).all()
    finally:
        vec.close()


def test_per_task_env_presets_parse_like_their_configs():
    """`--env.type=ravens_kitting` is `--env.type=ravens --env.task=assembling-kits`; one preset per
    task, named like configs/ravens_<name>.json; a conflicting --env.task is refused by name."""
    from dataclasses import dataclass
    from pathlib import Path

    import draccus
    from lerobot.envs.configs import EnvConfig

    from lerobot_transporter.envs import TASKS
    from lerobot_transporter.envs.configuration_ravens import TASK_ENV_TYPES, RavensEnvConfig

    @dataclass
    class Cli:
        env: EnvConfig

    assert set(TASK_ENV_TYPES) == set(TASKS)
    configs = Path(__file__).resolve().parent.parent / "configs"
    for type_name in TASK_ENV_TYPES.values():
        assert (configs / f"{type_name}.json").is_file(), type_name
        assert type_name in EnvConfig.get_known_choices()
    cfg = draccus.parse(Cli, args=["--env.type=ravens_kitting", "--env.heightmap_source=orthographic"]).env
    assert isinstance(cfg, RavensEnvConfig) and cfg.type == "ravens_kitting"
    assert cfg.task == "assembling-kits" and cfg.gym_id == "ravens/assembling-kits-v1"
    assert cfg.heightmap_source == "orthographic" and cfg.gym_kwargs["split"] == "test"
    with pytest.raises(ValueError, match=r"ravens_kitting.*'assembling-kits'.*ravens_block_insertion"):
        make_env_config("ravens_kitting", task="block-insertion")
