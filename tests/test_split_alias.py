""""split" names the object split everywhere; the old names (``mode``, ``--env.mode``,
``--env-mode``, ``--seed-split``, ``seed_split``) keep working as deprecated aliases that warn."""

import json
import os
from dataclasses import dataclass

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import pytest

from lerobot_transporter.envs.tasks.assembling_kits import AssemblingKits
from lerobot_transporter.envs.tasks.base import resolve_split


def test_task_split_and_its_deprecated_mode():
    assert AssemblingKits("test").split == "test" and AssemblingKits(split="val").split == "val"
    with pytest.warns(FutureWarning, match="mode"):
        task = AssemblingKits(mode="test")
    assert task.split == "test" and set(task.shape_ids()) == set(range(14, 20))
    with pytest.warns(FutureWarning, match="Task.split"):
        assert task.mode == "test"
    with pytest.raises(ValueError, match="split"):
        AssemblingKits("bogus")


def test_resolve_split_refuses_two_different_values():
    assert resolve_split("val", None, "train", "x") == "val"
    with pytest.warns(FutureWarning):
        assert resolve_split("train", "test", "train", "x") == "test"  # split at its default: mode wins
    with pytest.warns(FutureWarning), pytest.raises(ValueError, match="pass only split"):
        resolve_split("val", "test", "train", "x")


def test_env_kwarg_split_and_its_deprecated_mode():
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401

    env = gym.make("ravens/assembling-kits-v1", heightmap_source="orthographic", split="test")
    assert env.unwrapped.ravens_task.split == "test"
    env.close()
    with pytest.warns(FutureWarning, match="RavensEnv: `mode`"):
        env = gym.make("ravens/assembling-kits-v1", heightmap_source="orthographic", mode="test")
    assert env.unwrapped.ravens_task.split == "test"
    env.close()


def test_lerobot_config_split_and_its_deprecated_mode(tmp_path):
    pytest.importorskip("lerobot")
    import draccus
    from lerobot.envs.configs import EnvConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()

    @dataclass
    class Cli:
        env: EnvConfig

    cfg = draccus.parse(Cli, args=["--env.type=ravens", "--env.split=val"]).env
    assert cfg.split == "val" and cfg.gym_kwargs["split"] == "val" and "mode" not in cfg.gym_kwargs
    assert draccus.parse(Cli, args=["--env.type=ravens"]).env.split == "test"
    with pytest.warns(FutureWarning, match="env: `mode`"):
        cfg = draccus.parse(Cli, args=["--env.type=ravens", "--env.mode=train"]).env
    assert cfg.split == "train" and cfg.mode is None and cfg.gym_kwargs["split"] == "train"
    # a config saved before the rename
    saved = tmp_path / "config.json"
    saved.write_text(json.dumps({"env": {"type": "ravens", "task": "assembling-kits", "mode": "val"}}))
    with pytest.warns(FutureWarning):
        cfg = draccus.parse(Cli, config_path=str(saved), args=[]).env
    assert cfg.split == "val" and cfg.mode is None
    with pytest.raises(Exception) as refused:  # draccus wraps the config's ValueError
        draccus.parse(Cli, args=["--env.type=ravens", "--env.split=bogus"])
    assert "env.split: expected one of" in str(refused.value) + str(refused.value.__cause__)


@pytest.mark.parametrize("module, old, extra", [
    ("run_oracle", "--mode", []),
    ("teleop", "--mode", ["--task", "block-insertion", "--root", "x", "--operator", "a"]),
    ("visualize", "--env-mode", []),
    ("record", "--seed-split", []),
])
def test_cli_split_flag_and_its_deprecated_alias(module, old, extra):
    import importlib

    build_parser = importlib.import_module(f"lerobot_transporter.scripts.{module}").build_parser
    assert build_parser().parse_args([*extra, "--split", "val"]).split == "val"
    with pytest.warns(FutureWarning, match=f"{old} is deprecated, use --split"):
        assert build_parser().parse_args([*extra, old, "val"]).split == "val"
    assert old not in build_parser().format_help()


def test_record_config_split_and_the_deprecated_seed_split(tmp_path):
    from lerobot_transporter.datasets.recorder import RecordConfig, record
    from lerobot_transporter.datasets.writer import RecordingRefused

    cfg = RecordConfig("block-insertion", 1, tmp_path / "a", "local/a", split="val")
    assert cfg.identity("d")["seed_split"] == "val" and cfg.identity("d")["first_seed"] == 2_000_001
    assert cfg.env_config()["split"] == "val"
    with pytest.warns(FutureWarning, match="seed_split"), pytest.raises(RecordingRefused, match=r"split \(--split\)"):
        record("block-insertion", 1, tmp_path / "b", "local/b", seed_split="bogus")


@pytest.mark.parametrize("field, value, match", [
    ("episodes", 0, r"episodes \(--episodes\) must be >= 1"),
    ("workers", 0, r"workers \(--workers\) must be >= 1"),
    ("split", "dev", r"split \(--split\) must be one of"),
    ("heightmap_source", "lidar", r"heightmap_source \(--heightmap-source\)"),
    ("shard", (2, 2), r"shard \(--shard\) must be i/n"),
    ("task", "no-such-task", r"task \(--task\).*block-insertion"),
])
def test_record_config_names_the_bad_field(tmp_path, field, value, match):
    from lerobot_transporter.datasets.recorder import RecordConfig
    from lerobot_transporter.datasets.writer import RecordingRefused

    args = dict(task="block-insertion", episodes=1, root=tmp_path / "a", repo_id="local/a")
    args[field] = value
    with pytest.raises(RecordingRefused, match=match):
        RecordConfig(**args)
    assert not (tmp_path / "a").exists()
