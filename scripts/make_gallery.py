"""Render the task gallery: docs/tasks/<task>.png, the fused colour map at reset and after the oracle.

    .venv/bin/python scripts/make_gallery.py                 # every task, seed 0
    .venv/bin/python scripts/make_gallery.py --tasks block-insertion --seed 2

Images come from the paper's observation path (three RGB-D cameras fused into the top-down
colour map). Each picture shows the map at reset (left) and after the oracle's last step
(right), upscaled 2x, with the task name and the oracle's total reward.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import lerobot_transporter.envs  # noqa: F401
from lerobot_transporter.envs import TASKS, gym_id


def panel(color: np.ndarray, label: str, scale: int = 2) -> np.ndarray:
    img = cv2.resize(np.ascontiguousarray(color[..., ::-1]), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    bar = np.full((28, img.shape[1], 3), 255, np.uint8)
    cv2.putText(bar, label, (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([bar, img])


def render_task(task: str, seed: int, source: str) -> tuple[np.ndarray, float, int]:
    env = gym.make(gym_id(task), heightmap_source=source)
    obs, _ = env.reset(seed=seed)
    first = obs["pixels"]["color"]
    total, steps, done = 0.0, 0, False
    while not done:
        action = env.unwrapped.oracle_action()
        if action is None:
            break
        obs, r, term, trunc, _ = env.step(action)
        total, steps, done = total + r, steps + 1, term or trunc
    env.close()
    left = panel(first, "reset")
    right = panel(obs["pixels"]["color"], f"after oracle: {steps} steps, reward {total:.2f}")
    gap = np.full((left.shape[0], 8, 3), 255, np.uint8)
    title = np.full((34, left.shape[1] * 2 + 8, 3), 255, np.uint8)
    cv2.putText(title, f"{task} (seed {seed})", (6, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2, cv2.LINE_AA)
    return np.vstack([title, np.hstack([left, gap, right])]), total, steps


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="*", default=list(TASKS), help="tasks to render (default: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--source", default="cameras", choices=["cameras", "orthographic"])
    ap.add_argument("--out", type=Path, default=Path("docs/tasks"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for task in args.tasks:
        img, total, steps = render_task(task, args.seed, args.source)
        path = args.out / f"{task}.png"
        cv2.imwrite(str(path), img)
        print(f"{path}: {steps} oracle steps, total reward {total:.3f}", flush=True)


if __name__ == "__main__":
    main()
