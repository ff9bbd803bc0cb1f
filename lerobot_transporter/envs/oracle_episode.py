# SPDX-License-Identifier: Apache-2.0
"""One scripted-oracle episode in a gymnasium Ravens env: the loop every oracle consumer shares.

``run_oracle_episode(env, seed)`` resets ``env`` with ``seed`` and steps it with
``env.unwrapped.oracle_action()`` until the episode ends (terminated or truncated) or the oracle
gives up (returns None, e.g. a kit shape it cannot place). ``on_obs`` sees every observation:
the reset's, then each step's. Used by ``ravens-oracle``, the task gallery, the oracle-success
benchmark and the tests; imports neither pybullet nor torch itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass
class OracleEpisode:
    """What one oracle episode returned."""

    total_reward: float  # sum of the step rewards
    steps: int  # env.step calls made
    info: dict  # the last step's info (the reset's if no step was made)
    first_obs: dict  # the reset's observation
    last_obs: dict  # the last observation (the reset's if no step was made)
    gave_up: bool  # the oracle returned None before the episode ended

    @property
    def success(self) -> bool:
        """The env's own verdict after the last step (``info['is_success']``)."""
        return bool(self.info.get("is_success", False))


def run_oracle_episode(env, seed: int, on_obs: Callable[[dict], None] | None = None) -> OracleEpisode:
    """Reset ``env`` with ``seed`` and play the oracle to the episode's end (or until it gives up)."""
    obs, info = env.reset(seed=seed)
    first = obs
    if on_obs is not None:
        on_obs(obs)
    total, steps, done, gave_up = 0.0, 0, False, False
    while not done:
        action = env.unwrapped.oracle_action()
        if action is None:
            gave_up = True
            break
        obs, reward, terminated, truncated, info = env.step(action)
        if on_obs is not None:
            on_obs(obs)
        total, steps, done = total + float(reward), steps + 1, terminated or truncated
    return OracleEpisode(total_reward=total, steps=steps, info=info, first_obs=first, last_obs=obs, gave_up=gave_up)
