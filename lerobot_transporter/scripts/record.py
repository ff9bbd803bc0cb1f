"""ravens-record: record oracle demonstrations of a Ravens task as a LeRobot v3 dataset.

Examples::

    ravens-record --task block-insertion --episodes 10 --root data/block_insertion
    ravens-record --task block-insertion --episodes 1000 --root data/bi --workers 4 \\
        --repo-id user/ravens_block_insertion --push
    # several machines: the same command with --shard i/n, each into its own root, then
    ravens-record --merge data/bi-0 data/bi-1 --root data/bi --repo-id user/ravens_block_insertion

Running the same command again continues where it stopped (also after Ctrl-C or kill -9):
finished episodes are committed to the dataset as it records, and the seeds already tried
are skipped. The dataset is a plain LeRobot v3 dataset: `LeRobotDataset`, `lerobot-train`,
`lerobot-dataset-viz` read it without this project.

Seeds: train 1000000 + 2i (even), val 2000001 + 2i, test 3000001 + 2i (odd); disjoint, and
away from lerobot-eval's default seeds 1000, 1001, ... . Only episodes the oracle completes
(total reward > 0.99) are kept unless --keep-failures.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
from pathlib import Path

from lerobot_transporter.scripts import DeprecatedAlias


def _shard(text: str) -> tuple[int, int]:
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected i/n (e.g. 0/4), got {text!r}") from exc
    if n < 1 or not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"expected i/n with 0 <= i < n, got {text!r}")
    return i, n


def build_parser() -> argparse.ArgumentParser:
    from lerobot_transporter.envs import TASKS
    from lerobot_transporter.schema import SPLITS

    ap = argparse.ArgumentParser(
        prog="ravens-record", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--task", default=None, help=f"task name, one of: {', '.join(TASKS)}")
    ap.add_argument("--episodes", type=int, default=None,
                    help="number of episodes the dataset should hold (kept episodes; with --shard, the total over all shards)")
    ap.add_argument("--root", type=Path, required=False, help="local dataset directory (created; re-run to resume)")
    ap.add_argument("--repo-id", default=None,
                    help="dataset repo id, '<user>/<name>' to push (default: local/ravens_<task>)")
    ap.add_argument("--workers", type=int, default=1, help="simulator processes (K >= 1); the result does not depend on K")
    ap.add_argument("--in-process", action="store_true",
                    help="with --workers 1: simulate in this process instead of a worker process (by default, on a "
                         "machine with more than one CPU, writing overlaps the simulation of the next episodes)")
    ap.add_argument("--shard", type=_shard, default=(0, 1),
                    help="record shard i of n (i/n) of the seed range, for several machines; merge with --merge")
    ap.add_argument("--split", choices=SPLITS, default="train",
                    help="seed range and env object split: train 1000000+2i, val 2000001+2i, test 3000001+2i")
    ap.add_argument("--seed-split", dest="split", choices=SPLITS, action=DeprecatedAlias, new_flag="--split",
                    help=argparse.SUPPRESS)
    ap.add_argument("--first-seed", type=int, default=None,
                    help="override the split's first seed (step stays 2), e.g. to record chosen seeds on purpose")
    ap.add_argument("--keep-failures", action="store_true",
                    help="also keep episodes the oracle did not complete (total reward <= 0.99)")
    ap.add_argument("--include-cameras", action="store_true",
                    help="also store the raw 640x480 RGB-D images of the 3 cameras (about 30x more disk)")
    ap.add_argument("--include-state", action="store_true",
                    help="also store observation.environment_state, the ground-truth object state "
                         "(the GT-State baselines' input; docs/baselines.md)")
    ap.add_argument("--no-maps", dest="include_maps", action="store_false",
                    help="with --include-state: leave out the top-down colour and height maps, a dataset for the "
                         "state-based policies only (gt_state_mlp), which loads far faster")
    ap.add_argument("--oracle", choices=["stochastic", "deterministic"], default="stochastic",
                    help="the demonstrator: stochastic (the paper's: pick pixel uniform over the object) or "
                         "deterministic (pick at the object's origin, fixed relative to it; the paper's 2DoF "
                         "block-insertion comparison)")
    ap.add_argument("--heightmap-source", choices=["cameras", "orthographic"], default="cameras",
                    help="fuse the 3 RGB-D cameras as the paper (default) or render one orthographic view (faster)")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace an existing dataset at --root recorded with other settings (datasets only)")
    ap.add_argument("--commit-every", type=int, default=0,
                    help="commit after every k kept episodes; 0 (default) = automatic (<= 5%% of the time, or <= 50%% "
                         "when the writing overlaps the simulation on a free CPU; >= every 60 s)")
    ap.add_argument("--push", action="store_true", help="push to the Hub with LeRobot's push_to_hub when done")
    ap.add_argument("--private", action="store_true", help="with --push: create a private repo")
    ap.add_argument("--merge", nargs="+", type=Path, default=None, metavar="SHARD_ROOT",
                    help="instead of recording: merge these finished shard datasets into --root (LeRobot's merge)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    return ap


def _fail(msg: str) -> int:
    print(f"ravens-record: {msg}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="ravens-record: %(message)s")
    from lerobot_transporter.datasets.card import write_card
    from lerobot_transporter.datasets.writer import RecordingRefused

    if args.root is None:
        return _fail("--root is required")
    command = "ravens-record " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    try:
        if args.merge:
            from lerobot_transporter.datasets.recorder import merge_shards

            repo_id = args.repo_id or f"local/{args.root.name}"
            root = merge_shards(args.merge, args.root, repo_id, overwrite=args.overwrite)
            write_card(root, repo_id)
            print(f"merged {len(args.merge)} shards into {root}")
        else:
            if args.task is None:
                return _fail("--task is required")
            if args.episodes is None:
                return _fail("--episodes is required")
            from lerobot_transporter.envs import TASKS

            if args.task not in TASKS:
                return _fail(f"unknown task {args.task!r}; valid tasks: {', '.join(TASKS)}")
            if args.episodes < 1:
                return _fail(f"--episodes must be >= 1, got {args.episodes}")
            if args.workers < 1:
                return _fail(f"--workers must be >= 1, got {args.workers}")
            from lerobot_transporter.datasets.recorder import record

            repo_id = args.repo_id or f"local/ravens_{args.task.replace('-', '_')}"
            res = record(
                args.task, args.episodes, args.root, repo_id,
                workers=args.workers, shard=args.shard, split=args.split,
                first_seed=args.first_seed, keep_failures=args.keep_failures,
                include_cameras=args.include_cameras, heightmap_source=args.heightmap_source,
                overwrite=args.overwrite, commit_every=args.commit_every, command=command,
                progress=not args.no_progress, pipeline=False if args.in_process else None,
                include_state=args.include_state, include_maps=args.include_maps, oracle=args.oracle,
            )
            root = res.root
            write_card(root, repo_id)
            for line in res.repaired:
                print(f"repaired: {line}")
            rate = res.added / res.elapsed_s * 3600 if res.elapsed_s > 0 else 0.0
            print(
                f"{root}: {res.episodes} episodes ({res.added} added, {res.failures_skipped} failed seeds skipped, "
                f"{rate:.0f} episodes/h, commits {res.commit_s:.1f} s of {res.elapsed_s:.1f} s)"
            )
            if res.interrupted:
                print("interrupted: re-run the same command to continue", file=sys.stderr)
                return 130
        if args.push:
            from lerobot_transporter.datasets.push import push_dataset

            push_dataset(root, repo_id, private=args.private)
            print(f"pushed {root} to https://huggingface.co/datasets/{repo_id}")
    except RecordingRefused as exc:
        return _fail(str(exc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
