"""What eval videos cost: block-insertion oracle episodes (orthographic height maps) with the
default top-down render and with the front camera view, each with and without rendering.

    python benchmarks/eval_video_cost.py --episodes 10 --out benchmarks/results/eval_video_cost.md

"Rendered" calls ``render()`` as ``lerobot-eval`` does for the episodes it films (after the reset
and after every step) and, for the front view, takes the episode's MP4 at the end
(``pop_render_videos``, what the eval hook collects); "not rendered" never calls ``render()``
(``lerobot-eval`` past its first 10 episodes, or with ``--eval.recording=true``). The four
settings run round-robin on the same seeds, so a change of machine load hits them alike. Times are
per episode (reset + steps + video), as CPU time of this process (pybullet's renderer and the
encoder's threads included; the steadier number on a shared machine) and as wall time; ratios
are against the default view without rendering (what an eval costs with videos off).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

SETTINGS = (  # (name, render_view, rendered)
    ("topdown, not rendered", "topdown", False),
    ("topdown, rendered", "topdown", True),
    ("front, not rendered", "front", False),
    ("front, rendered", "front", True),
)


def episode(env, seed: int, rendered: bool) -> tuple[float, float, int, int]:
    """(CPU s, wall s, steps, video frames) of one oracle episode."""
    u = env.unwrapped
    c0, w0 = time.process_time(), time.perf_counter()
    env.reset(seed=seed)
    if rendered:
        env.render()
    steps, done = 0, False
    while not done:
        action = u.oracle_action()
        if action is None:
            break
        _, _, term, trunc, _ = env.step(action)
        steps += 1
        done = term or trunc
        if rendered:
            env.render()
    frames = sum(clip.n_frames for clip in u.pop_render_videos())
    return time.process_time() - c0, time.perf_counter() - w0, steps, frames


def main(argv=None) -> None:
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401
    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.machine import cpu_model

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="block-insertion")
    ap.add_argument("--episodes", type=int, default=10, help="episodes per setting (seeds 0, 1, ...)")
    ap.add_argument("--out", default=None, help="also write the markdown here")
    args = ap.parse_args(argv)

    envs = {view: gym.make(gym_id(args.task), heightmap_source="orthographic", render_view=view)
            for view in ("topdown", "front")}
    fps = envs["front"].metadata["render_fps"]
    for _name, view, rendered in SETTINGS:  # warm-up: imports, shape caches, the encoder
        episode(envs[view], 10_000, rendered)
    load0 = os.getloadavg()[0]
    results = {name: [] for name, *_ in SETTINGS}
    for seed in range(args.episodes):
        for name, view, rendered in SETTINGS:
            results[name].append(episode(envs[view], seed, rendered))
    load1 = os.getloadavg()[0]
    for env in envs.values():
        env.close()

    base_cpu = np.mean([r[0] for r in results[SETTINGS[0][0]]])
    base_wall = np.mean([r[1] for r in results[SETTINGS[0][0]]])
    lines = [
        f"Command: `python benchmarks/eval_video_cost.py {' '.join(argv if argv is not None else sys.argv[1:])}`",
        "",
        f"CPU: {cpu_model()}; 1-min load average {load0:.1f} at the start, {load1:.1f} at the end "
        f"({os.cpu_count()} CPUs); task {args.task}, oracle, orthographic height maps, "
        f"{args.episodes} episodes per setting (seeds 0-{args.episodes - 1}); front view at {fps} fps.",
        "",
        "| setting | CPU s / episode | x default, not rendered | wall s / episode | x default, not rendered "
        "| steps / episode | video frames / episode |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, *_ in SETTINGS:
        cpu, wall, steps, frames = (np.array(col, float) for col in zip(*results[name]))
        lines.append(f"| {name} | {cpu.mean():.3f} | {cpu.mean() / base_cpu:.2f} | {wall.mean():.3f} | "
                     f"{wall.mean() / base_wall:.2f} | {steps.mean():.1f} | {frames.mean():.1f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
