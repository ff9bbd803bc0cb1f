"""The ground-truth environment state of a Ravens env (``observation.environment_state``).

Layout: ``lerobot_transporter.schema`` ("Environment state"): one 14-number slot per task body
(pose, bounding-box size, colour, mask), zero-padded to the task's ``max_objects``. Built on
``RavensEnv.object_state()`` (ids, poses, sizes and mask in the same slot order) plus each
body's colour. pybullet is imported only inside ``env_state`` (it runs in a live env).
"""

from __future__ import annotations

import numpy as np

from ..schema import describe_env_state_layout, encode_env_state, env_state_dim


def task_max_objects(task: str) -> int:
    """``max_objects`` of a task (the number of state slots), without building a simulator."""
    from .tasks import get_task_class

    return int(get_task_class(task).max_objects)


def task_env_state_dim(task: str) -> int:
    """Length of a task's environment state (``14 * max_objects``)."""
    return env_state_dim(task_max_objects(task))


def describe_task_layout(task: str) -> str:
    """``schema.describe_env_state_layout`` for a task name."""
    return describe_env_state_layout(task_max_objects(task), task)


def body_colors(client: int, ids) -> np.ndarray:
    """(N, 3) float32 RGB in [0, 1] of each body's first visual shape; zeros for ids < 0 or a
    body without a visual shape."""
    import pybullet as p

    ids = np.asarray(ids).reshape(-1)
    out = np.zeros((ids.shape[0], 3), np.float32)
    for k, body in enumerate(ids):
        if body < 0:
            continue
        shapes = p.getVisualShapeData(int(body), physicsClientId=client)
        if shapes:
            out[k] = shapes[0][7][:3]
    return out


def env_state(env, object_state: dict | None = None) -> np.ndarray:
    """The flat float32 environment state of a ``RavensEnv`` now (``object_state``: its
    ``object_state()`` when the caller already has it)."""
    s = env.object_state() if object_state is None else object_state
    colors = body_colors(env.world.client, s["object_ids"])
    return encode_env_state(s["object_poses"], s["object_sizes"], colors, s["object_mask"])


__all__ = ["env_state", "body_colors", "task_max_objects", "task_env_state_dim", "describe_task_layout"]
