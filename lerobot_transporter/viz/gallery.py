"""The task gallery (docs/tasks/<task>.png): the fused colour map at reset and after the oracle.

``oracle_episode`` plays the scripted oracle through one episode and returns the numbers the
picture shows; ``render`` draws the picture with the captions of ``sidecar.gallery_captions``
made from those numbers. ``scripts/make_gallery.py`` writes both, and
``tests/test_docs_figures.py`` re-runs one task's episode against its committed sidecar.
"""

from __future__ import annotations

import numpy as np

from . import sidecar


def oracle_episode(task: str, seed: int, source: str = "cameras") -> dict:
    """The oracle's episode from ``reset(seed=seed)``: first and last colour maps, steps, total
    reward, success (``info['is_success']`` after the last step)."""
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401  (registers the ids)
    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.envs.oracle_episode import run_oracle_episode

    env = gym.make(gym_id(task), heightmap_source=source)
    try:
        ep = run_oracle_episode(env, seed)
    finally:
        env.close()
    return {"first": ep.first_obs["pixels"]["color"], "last": ep.last_obs["pixels"]["color"], "steps": ep.steps,
            "total_reward": ep.total_reward, "success": ep.success}


def panel(color: np.ndarray, label: str, scale: int = 2) -> np.ndarray:
    import cv2

    img = cv2.resize(np.ascontiguousarray(color[..., ::-1]), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    bar = np.full((28, img.shape[1], 3), 255, np.uint8)
    cv2.putText(bar, label, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([bar, img])


def render(first: np.ndarray, last: np.ndarray, captions: dict) -> np.ndarray:
    """The gallery picture (BGR, for cv2.imwrite): title over the two labelled panels."""
    import cv2

    left = panel(first, captions["left"])
    right = panel(last, captions["right"])
    gap = np.full((left.shape[0], 8, 3), 255, np.uint8)
    title = np.full((34, left.shape[1] * 2 + 8, 3), 255, np.uint8)
    cv2.putText(title, captions["title"], (6, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2, cv2.LINE_AA)
    return np.vstack([title, np.hstack([left, gap, right])])


def gallery_record(task: str, seed: int, source: str, episode: dict) -> dict:
    """The sidecar values of one gallery picture (without image hash and ``made_by``)."""
    from lerobot_transporter.envs import gym_id

    return {
        "kind": "task-gallery",
        "task": task,
        "env_id": gym_id(task),
        "seed": seed,
        "heightmap_source": source,
        "oracle": {"steps": episode["steps"], "total_reward": episode["total_reward"], "success": episode["success"]},
        "captions": sidecar.gallery_captions(task, seed, episode["steps"], episode["total_reward"]),
    }
