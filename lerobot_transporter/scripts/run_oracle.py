"""ravens-oracle: run the scripted oracle on a Ravens task and report its rewards.

Example::

    ravens-oracle --task block-insertion --episodes 5 --seed 0
    ravens-oracle --task block-insertion --episodes 1 --save-frames outputs/frames

Seeds are ``seed, seed + 2, seed + 4, ...`` (train seeds are even, as in Ravens).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from lerobot_transporter.schema import SPLITS
from lerobot_transporter.scripts import DeprecatedAlias


def build_parser() -> argparse.ArgumentParser:
    from lerobot_transporter.envs import TASKS

    ap = argparse.ArgumentParser(
        prog="ravens-oracle", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--task", default="block-insertion", help=f"task name, one of: {', '.join(TASKS)}")
    ap.add_argument("--episodes", type=int, default=3, help="number of oracle episodes (>= 1)")
    ap.add_argument("--seed", type=int, default=0, help="first seed; episode i uses seed + 2*i")
    ap.add_argument(
        "--heightmap-source", choices=["cameras", "orthographic"], default="cameras",
        help="how observations are rendered: 3 fused RGB-D cameras (paper) or one orthographic view",
    )
    ap.add_argument("--split", choices=SPLITS, default="train", help="object split")
    ap.add_argument("--mode", dest="split", choices=SPLITS, action=DeprecatedAlias, new_flag="--split",
                    help=argparse.SUPPRESS)
    ap.add_argument("--save-frames", type=Path, default=None, help="write the colour map of every step as PNG here")
    ap.add_argument("--json", action="store_true", help="print one JSON line per episode instead of text")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.episodes < 1:
        print(f"ravens-oracle: --episodes must be >= 1, got {args.episodes}", file=sys.stderr)
        return 2
    import gymnasium as gym
    from tqdm import tqdm

    from lerobot_transporter.envs import get_task_class, gym_id
    from lerobot_transporter.envs.oracle_episode import run_oracle_episode

    try:
        get_task_class(args.task)
    except ValueError as exc:
        print(f"ravens-oracle: {exc}", file=sys.stderr)
        return 2
    env = gym.make(gym_id(args.task), heightmap_source=args.heightmap_source, split=args.split)
    totals = []
    bar = tqdm(range(args.episodes), desc=args.task, unit="ep", disable=args.json)
    for i in bar:
        seed = args.seed + 2 * i
        t0 = time.perf_counter()
        frames = []
        ep = run_oracle_episode(env, seed, on_obs=lambda obs, frames=frames: frames.append(obs["pixels"]["color"]))
        total, steps = ep.total_reward, ep.steps
        totals.append(total)
        record = {"seed": seed, "total_reward": round(total, 4), "steps": steps, "seconds": round(time.perf_counter() - t0, 3)}
        if args.save_frames is not None:
            import cv2

            out = args.save_frames / f"{args.task}_seed{seed}"
            out.mkdir(parents=True, exist_ok=True)
            for k, frame in enumerate(frames):
                cv2.imwrite(str(out / f"step{k:02d}.png"), np.ascontiguousarray(frame[..., ::-1]))
        if args.json:
            print(json.dumps(record), flush=True)
        else:
            bar.write(f"seed {seed}: total reward {total:.3f} in {steps} steps, {record['seconds']:.2f} s")
    env.close()
    ok = float(np.mean(np.asarray(totals) > 0.99))
    if not args.json:
        print(f"{args.task}: oracle success {ok:.0%}, mean total reward {np.mean(totals):.3f} over {len(totals)} episodes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
