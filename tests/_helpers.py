"""Helpers shared by the task tests: a robot-free scene env and an oracle rollout."""

from __future__ import annotations

import numpy as np


class SceneEnv:
    """A task's scene in a bare World (no robot): exactly what a task needs of the env."""

    def __init__(self, task_cls, **task_kwargs):
        from lerobot_transporter.envs.world import World

        self.world = World()
        self.task = task_cls(**task_kwargs)

    def render_oracle(self):
        from lerobot_transporter.envs.cameras import render_orthographic_maps
        from lerobot_transporter.envs.tasks.base import TASK_BOUNDS
        from lerobot_transporter.schema import PIXEL_SIZE

        return render_orthographic_maps(self.world.client, TASK_BOUNDS, PIXEL_SIZE, segmentation=True)

    def reset(self, seed):
        self.rng = np.random.default_rng(seed)
        self.oracle_rng = np.random.default_rng([seed, 1])
        self.world.reset()
        self.task.reset(self)
        self.world.settle()
        return self


def run_oracle(env, seed):
    """Reset ``env`` (a gymnasium env) with ``seed`` and run the oracle to the end.

    Returns (total reward, steps, last info); fails if the oracle gives up early.
    """
    from lerobot_transporter.envs.oracle_episode import run_oracle_episode

    ep = run_oracle_episode(env, seed)
    assert not ep.gave_up, f"seed {seed}: the oracle gave up after {ep.steps} steps"
    return ep.total_reward, ep.steps, ep.info


def scene_state(env):
    """(poses, sizes) of the real objects in a gymnasium Ravens env's ground-truth state."""
    info = env.unwrapped.object_state()
    return info["object_poses"][info["object_mask"]], info["object_sizes"][info["object_mask"]]


class FakeWorld:
    """Poses set by hand: what the reward code reads of the world."""

    def __init__(self):
        self.poses = {}

    def get_pose(self, body):
        return self.poses[body]


class FakeEnv:
    """A simulator-free env for reward tests on constructed states."""

    def __init__(self):
        self.world = FakeWorld()


def oracle_total(task: str, seed: int, split: str = "train") -> float:
    """Total reward of one oracle episode of ``task`` (orthographic maps), env closed after."""
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401
    from lerobot_transporter.envs import gym_id

    env = gym.make(gym_id(task), heightmap_source="orthographic", split=split)
    try:
        return run_oracle(env, seed)[0]
    finally:
        env.close()


def oracle_failures(env_id: str, seeds) -> list[tuple[int, float, int]]:
    """(seed, total, steps) of every seed whose oracle episode ends below total reward 0.99."""
    import gymnasium as gym

    env = gym.make(env_id, heightmap_source="orthographic")
    try:
        failures = []
        for seed in seeds:
            total, steps, _ = run_oracle(env, seed)
            if total < 0.99:
                failures.append((seed, total, steps))
        return failures
    finally:
        env.close()


def load_benchmark(name: str):
    """The module of ``benchmarks/<name>.py`` (benchmarks are scripts, not a package)."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module
