"""First-action reward of one checkpoint for several ``test_time_rotations`` K, side by side.

For each seed the env is reset, the policy acts once with each K on the same observation
(the env is reset to the same seed before each action), and the reward of that one action is
recorded: for block-insertion it is 1 for an insertion, 0 otherwise. A cheap way to choose K
on validation seeds (default 5000+, the sample-efficiency benchmark's validation seeds) before
running the full protocol (``sample_efficiency.py --test-time-rotations K``).

    python benchmarks/test_time_rotations.py \\
        --policy-path outputs/sample_efficiency/block-insertion/n1/train/checkpoints/000500/pretrained_model \\
        --task block-insertion --views 1 4 6 8 --episodes 100 --heightmap-source orthographic
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy-path", required=True, help="a TransporterPolicy checkpoint (pretrained_model dir)")
    ap.add_argument("--task", required=True, help="Ravens task, e.g. block-insertion")
    ap.add_argument("--views", nargs="+", type=int, default=[1, 4, 6, 8], help="values of K to compare")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=5000, help="first seed (5000+ = validation seeds)")
    ap.add_argument("--heightmap-source", default="cameras", choices=["cameras", "orthographic"])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", type=Path, default=None, help="markdown file for the table")
    return ap


def main(argv=None) -> None:
    args = build_parser().parse_args(argv)
    if not args.views or min(args.views) < 1:
        raise SystemExit(f"--views: expected integers >= 1, got {args.views}")
    import gymnasium as gym
    import numpy as np
    import torch
    from tqdm import tqdm

    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.viz.qmaps import observation_batch
    from lerobot_transporter.viz.wrapper import load_policy, split_observation

    torch.set_num_threads(1)
    policy = load_policy(args.policy_path, device=args.device)
    env = gym.make(gym_id(args.task), heightmap_source=args.heightmap_source, split="test")
    rewards = {k: [] for k in args.views}
    seconds = {k: 0.0 for k in args.views}
    try:
        for i in tqdm(range(args.episodes), desc="seeds"):
            seed = args.seed + i
            obs, _ = env.reset(seed=seed)
            color, height, _, _ = split_observation(obs)
            batch = observation_batch(policy, color, height)
            for k in args.views:
                policy.config.test_time_rotations = k
                t = time.perf_counter()
                action = policy.select_action(batch)[0].cpu().numpy().astype(np.float32)
                seconds[k] += time.perf_counter() - t
                env.reset(seed=seed)
                _, reward, *_ = env.step(action)
                rewards[k].append(float(reward))
    finally:
        env.close()
    base = seconds[args.views[0]] / args.episodes
    lines = [f"Command: `python benchmarks/test_time_rotations.py {' '.join(argv if argv is not None else sys.argv[1:])}`",
             "", f"{args.task}, {args.episodes} seeds from {args.seed}, checkpoint `{args.policy_path}`; reward of the "
             "first action (x100), and seconds per select_action on this machine.", "",
             "| test_time_rotations | first-action reward x100 | s per action | vs first row |", "|---|---|---|---|"]
    for k in args.views:
        s = seconds[k] / args.episodes
        lines.append(f"| {k} | {100 * np.mean(rewards[k]):.1f} | {s:.3f} | {s / base:.2f}x |")
    table = "\n".join(lines) + "\n"
    print(table)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(table)


if __name__ == "__main__":
    main()
