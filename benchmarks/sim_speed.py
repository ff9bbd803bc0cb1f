"""Simulation speed: seconds per oracle episode and per env step, camera vs orthographic path.

Runs the oracle on train seeds (0, 2, 4, ...) of each task with both heightmap sources in
the same process, and prints a markdown table with the speed-up over the original Ravens,
measured on this machine class (see ../shared/reference/ravens-facts.md §5; the original
cannot run here, it needs TensorFlow and its own assets, so its figures are the anchor).

    python benchmarks/sim_speed.py --episodes 3 --out benchmarks/results/sim_speed.md
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import gymnasium as gym
import numpy as np

import lerobot_transporter.envs  # noqa: F401
from lerobot_transporter.envs import TASKS, gym_id

#: Original Ravens, seconds per oracle episode on this machine class (facts §5).
ANCHOR_S_PER_EPISODE = {
    "block-insertion": 7.5,
    "block-insertion-translation": 5.9,
    "block-insertion-sixdof": 6.0,
    "place-red-in-green": 27.1,
    "towers-of-hanoi": 32.2,
    "align-box-corner": 6.6,
    "stack-block-pyramid": 49.9,
    "palletizing-boxes": 167.9,
    "assembling-kits": 40.2,
    "packing-boxes": 31.9,
    "manipulating-rope": 22.7,
    "sweeping-piles": 72.4,
}


def run(task: str, source: str, episodes: int) -> dict:
    env = gym.make(gym_id(task), heightmap_source=source)
    ep_times, step_times, reset_times, totals = [], [], [], []
    for i in range(episodes):
        t0 = time.perf_counter()
        env.reset(seed=2 * i)
        t1 = time.perf_counter()
        reset_times.append(t1 - t0)
        total, done = 0.0, False
        while not done:
            action = env.unwrapped.oracle_action()
            if action is None:
                break
            s0 = time.perf_counter()
            _, r, term, trunc, _ = env.step(action)
            step_times.append(time.perf_counter() - s0)
            total += r
            done = term or trunc
        ep_times.append(time.perf_counter() - t0)
        totals.append(total)
    env.close()
    return {
        "s_per_episode": float(np.mean(ep_times)),
        "s_per_reset": float(np.mean(reset_times)),
        "s_per_step": float(np.mean(step_times)) if step_times else float("nan"),
        "success": float(np.mean(np.asarray(totals) > 0.99)),
        "steps": len(step_times) / episodes,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="*", default=sorted(TASKS), help="task names (default: all registered)")
    ap.add_argument("--episodes", type=int, default=3, help="oracle episodes per task and source")
    ap.add_argument("--sources", nargs="*", default=["cameras", "orthographic"], help="heightmap sources")
    ap.add_argument("--out", default=None, help="also write the markdown table here")
    args = ap.parse_args(argv)

    lines = [
        f"Command: `python benchmarks/sim_speed.py {' '.join(argv if argv is not None else sys.argv[1:])}`",
        f"Machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"{args.episodes} oracle episodes per row (train seeds 0, 2, ...), 480 Hz physics.",
        "",
        "| task | source | oracle success | steps/ep | s/reset | s/step | s/episode | original s/episode | speed-up |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    print("\n".join(lines), flush=True)
    for task in args.tasks:
        for source in args.sources:
            r = run(task, source, args.episodes)
            anchor = ANCHOR_S_PER_EPISODE.get(task)
            speed = f"{anchor / r['s_per_episode']:.1f}x" if anchor else "-"
            line = (
                f"| {task} | {source} | {r['success']:.2f} | {r['steps']:.1f} | {r['s_per_reset']:.3f} | "
                f"{r['s_per_step']:.3f} | {r['s_per_episode']:.3f} | {anchor if anchor else '-'} | {speed} |"
            )
            lines.append(line)
            print(line, flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
