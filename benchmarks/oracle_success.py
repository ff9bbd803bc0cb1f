"""Oracle quality: for each task, the fraction of oracle episodes with total reward > 0.99.

    python benchmarks/oracle_success.py --seeds 100 --workers 2 --out benchmarks/results/oracle_success.md

Seeds are the train seeds 0, 2, 4, ... (those the demonstrations use). Observations use the
orthographic source: the oracle itself reads the top-down segmentation and never the
observation, so the source changes the speed only. Failing seeds are listed so each can be
reproduced with ``ravens-oracle --task <task> --seed <seed> --episodes 1``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import platform
import sys
import time

import numpy as np


def _episode(job):
    task, seed, split = job
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401
    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.envs.oracle_episode import run_oracle_episode

    env = _ENVS.get((task, split))
    if env is None:
        env = _ENVS[(task, split)] = gym.make(gym_id(task), heightmap_source="orthographic", split=split)
    t0 = time.perf_counter()
    total = run_oracle_episode(env, seed).total_reward
    return task, seed, total, time.perf_counter() - t0


_ENVS: dict = {}


def main(argv=None) -> None:
    from lerobot_transporter.envs import TASKS
    from lerobot_transporter.schema import SPLITS
    from lerobot_transporter.scripts import DeprecatedAlias

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="*", default=list(TASKS))
    ap.add_argument("--seeds", type=int, default=100, help="episodes per task (train seeds 0, 2, ...)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes")
    ap.add_argument("--split", default="train", choices=SPLITS, help="env object split")
    ap.add_argument("--mode", dest="split", choices=SPLITS, action=DeprecatedAlias, new_flag="--split",
                    help=argparse.SUPPRESS)
    ap.add_argument("--out", default=None, help="also write the markdown table here")
    args = ap.parse_args(argv)

    header = [
        f"Command: `python benchmarks/oracle_success.py {' '.join(argv if argv is not None else sys.argv[1:])}`",
        f"Machine: {platform.machine()}, Python {platform.python_version()}; {args.seeds} train seeds per task, "
        f"split {args.split}; seconds per episode with {args.workers} worker processes sharing the CPU.",
        "",
        "| task | episodes | success (total > 0.99) | mean total reward | s/episode | failing seeds |",
        "|---|---|---|---|---|---|",
    ]
    print("\n".join(header), flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.write("\n".join(header) + "\n")
    # Task by task, each row printed and written as soon as its seeds are done.
    with mp.get_context("spawn").Pool(args.workers) as pool:
        for task in args.tasks:
            jobs = [(task, 2 * i, args.split) for i in range(args.seeds)]
            rows = sorted((seed, total, sec) for _, seed, total, sec in pool.imap_unordered(_episode, jobs, chunksize=1))
            totals = np.array([r[1] for r in rows])
            fails = [str(r[0]) for r in rows if r[1] <= 0.99]
            line = (
                f"| {task} | {len(rows)} | {np.mean(totals > 0.99):.0%} | {totals.mean():.3f} | "
                f"{np.mean([r[2] for r in rows]):.2f} | {', '.join(fails[:12]) + (' ...' if len(fails) > 12 else '') or '-'} |"
            )
            print(line, flush=True)
            if args.out:
                with open(args.out, "a") as f:
                    f.write(line + "\n")


if __name__ == "__main__":
    main()
