"""Recording speed and disk cost of oracle demonstrations as LeRobot datasets.

For each task: episodes per hour with 1 and 2 workers (recording into a fresh dataset), the same
episodes simulated without writing (the writing overhead, side by side), and bytes per frame on
disk with the maps only and with the raw cameras. Prints a markdown table.

With 1 worker the recorder simulates in a worker process and writes in the main one, overlapping
the two (its default on a multi-core machine); ``--in-process`` adds a row for the recorder
simulating and writing in one process (``ravens-record --in-process``), where every write
waits for the simulation and the reverse.

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/record_speed.py --tasks block-insertion --episodes 3 \\
        --heightmap-source orthographic
"""

from __future__ import annotations

import argparse
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path


def dir_bytes(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file() and "ravens_recording" not in p.name)


def sim_only(task: str, seeds: list[int], heightmap_source: str, include_cameras: bool) -> float:
    import gymnasium as gym

    from lerobot_transporter.datasets.recorder import simulate_episode
    from lerobot_transporter.envs import gym_id

    env = gym.make(gym_id(task), heightmap_source=heightmap_source, include_cameras=include_cameras)
    t0 = time.perf_counter()
    for s in seeds:
        simulate_episode(env, s, include_cameras)
    dt = time.perf_counter() - t0
    env.close()
    return dt


def render(rows, args, command, sims=None) -> str:
    lines = [f"Command: `{command}`", "",
             f"Machine: {platform.machine()}, {__import__('os').cpu_count()} CPUs, Python {platform.python_version()}; "
             f"heightmap source: {args.heightmap_source}; episodes per run: {args.episodes}. The writing overhead "
             "compares each 1-worker recording against simulating the same seeds without writing (in one "
             "process); '1' overlaps writing with a worker process's simulation, '1 (in-process)' does both in one.", "",
             "| task | workers | stored | episodes | frames | episodes/h (recording) | sim-only episodes/h | writing overhead | commit s | MB/frame on disk |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for task, k, n, frames, wall, commit_s, sim, bpf, stored in rows:
        rate = n / wall * 3600
        if sim == sim:  # not NaN
            sim_rate = f"{n / sim * 3600:.0f}"
            over = f"{(wall - sim) / sim * 100:+.0f}%"
        else:
            sim_rate, over = "-", "-"
        lines.append(f"| {task} | {k} | {stored} | {n} | {frames} | {rate:.0f} | {sim_rate} | {over} | {commit_s:.2f} | {bpf / 1e6:.3f} |")
    if sims and any(b is not None for b, _ in sims.values()):
        lines += ["", "Sim-only runs of the same seeds before and after the recordings (seconds; the overhead above "
                  "is against their mean):", "", "| task | before s | after s |", "|---|---|---|"]
        lines += [f"| {t} | {b:.1f} | {a:.1f} |" for t, (b, a) in sims.items() if b is not None]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="+", default=["block-insertion"])
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--heightmap-source", default="orthographic", choices=["orthographic", "cameras"])
    ap.add_argument("--skip-cameras", action="store_true", help="skip the --include-cameras size run")
    ap.add_argument("--in-process", action="store_true",
                    help="also record with 1 worker in-process (no pipelining), for comparison")
    ap.add_argument("--sim-before", action="store_true",
                    help="also simulate the seeds without writing before the recordings, and compare against the "
                         "mean of the before and after rates (the overhead is then less sensitive to drift)")
    ap.add_argument("--out", type=Path, default=None, help="markdown file, rewritten after every task")
    args = ap.parse_args(argv)
    command = "HF_HUB_OFFLINE=1 python benchmarks/record_speed.py " + " ".join(argv if argv is not None else sys.argv[1:])
    # warm imports (lerobot, torch) so they are not charged to the first run
    import lerobot.datasets.lerobot_dataset  # noqa: F401

    from lerobot_transporter.datasets.recorder import record, seed_for

    rows = []
    sims: dict = {}
    tmp = Path(tempfile.mkdtemp(prefix="record_speed_"))
    try:
        runs = [(k, None) for k in args.workers]
        if args.in_process:
            runs.insert(0, (1, False))
        for task in args.tasks:
            sim = float("nan")
            sim_before = None
            if args.sim_before:
                sim_before = sim_only(task, [seed_for("train", i) for i in range(args.episodes)], args.heightmap_source,
                                      False)
            for k, pipeline in runs:
                root = tmp / f"{task}-k{k}-{pipeline}"
                t0 = time.perf_counter()
                res = record(task, args.episodes, root, "local/bench", workers=k, progress=False,
                             heightmap_source=args.heightmap_source, commit_every=0, pipeline=pipeline)
                wall = time.perf_counter() - t0
                seeds = [seed_for("train", i) for i in range(res.tried)]
                frames = res.episodes and __import__("json").loads((root / "meta/info.json").read_text())["total_frames"]
                if k == 1 and sim != sim:
                    # simulate the same seeds without writing, before (--sim-before) and after the
                    # recording: on a shared machine the rate drifts between runs (the before run takes the
                    # first --episodes seeds: the same ones when the oracle fails none)
                    after = sim_only(task, seeds, args.heightmap_source, False)
                    sim = after if sim_before is None else (sim_before + after) / 2
                    sims[task] = (sim_before, after)
                label = "1 (in-process)" if pipeline is False else str(k)
                rows.append((task, label, res.episodes, frames, wall, res.commit_s, sim if k == 1 else float("nan"),
                             dir_bytes(root) / frames, "maps"))
            if not args.skip_cameras:
                root = tmp / f"{task}-cams"
                res = record(task, 1, root, "local/bench", progress=False, heightmap_source=args.heightmap_source,
                             include_cameras=True)
                frames = __import__("json").loads((root / "meta/info.json").read_text())["total_frames"]
                rows.append((task, 1, res.episodes, frames, res.elapsed_s, res.commit_s, float("nan"),
                             dir_bytes(root) / frames, "maps + 3 raw RGB-D cameras"))
            table = render(rows, args, command, sims)
            if args.out:
                args.out.parent.mkdir(parents=True, exist_ok=True)
                args.out.write_text(table)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(render(rows, args, command, sims))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
