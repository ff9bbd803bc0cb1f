"""Simulation speed: seconds per oracle episode and per env step, camera vs orthographic path.

Runs the oracle on train seeds (0, 2, 4, ...) of each task with both heightmap sources in
the same process, and prints a markdown table with the speed-up over the original Ravens
(google-research/ravens). The original's seconds per oracle episode are not measured by this
script: they are read from a results file (default benchmarks/results/sim_speed_original.json)
that records the original's oracle timed side by side with ours on one machine, on the same
seeds, with the machine and the date; the table names that file, machine and date. How that
file was made: docs/benchmarks/sim_speed.md. A task the file lacks gets "-".

    python benchmarks/sim_speed.py --episodes 3 --out benchmarks/results/sim_speed.md
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from lerobot_transporter.machine import cpu_model

ROOT = Path(__file__).resolve().parents[1]
#: Side-by-side measurement of the original Ravens oracle (task -> seconds per episode, ...).
DEFAULT_ORIGINAL = ROOT / "benchmarks" / "results" / "sim_speed_original.json"


def load_original(path: str | Path | None) -> dict:
    """The original's measurement file as a dict, {} when there is none (every row gets "-")."""
    if path is None or not Path(path).is_file():
        return {}
    with open(path) as f:
        return json.load(f)


def original_s_per_episode(original: dict, task: str) -> float | None:
    """The original's mean seconds per oracle episode for `task`, None when not measured."""
    entry = original.get("tasks", {}).get(task)
    if entry is None:
        return None
    value = entry.get("s_per_episode") if isinstance(entry, dict) else entry
    return None if value is None else float(value)


def _display_path(path: str | Path) -> str:
    p = Path(path).resolve()
    try:
        return str(p.relative_to(ROOT))
    except ValueError:
        return str(path)


def original_note(original: dict, path: str | Path | None) -> str:
    """One line saying where the "original s/episode" column comes from."""
    if not original:
        return (
            f"Original s/episode: no measurement file ({_display_path(path) if path else 'none given'}), "
            "so that column and the speed-up are '-'."
        )
    tasks = original.get("tasks", {})
    eps = sorted({int(v.get("episodes", 0)) for v in tasks.values() if isinstance(v, dict)})
    return (
        f"Original s/episode: {original.get('source', 'the original Ravens')} at "
        f"{str(original.get('commit', '?'))[:12]}, its oracle timed side by side with ours on "
        f"{original.get('cpu', '?')}, {original.get('date', '?')}, pybullet {original.get('pybullet', '?')}, "
        f"train seeds 0, 2, ... ({'/'.join(map(str, eps)) or '?'} episodes per task), one core each "
        f"(read from {_display_path(path)}; procedure in docs/benchmarks/sim_speed.md). The speed-up "
        "divides it by this run's figure, so it compares machines unless this run is on that CPU."
    )


TABLE_HEADER = [
    "| task | source | oracle success | episodes | steps/ep | s/reset | s/step | s/episode | original s/episode | speed-up |",
    "|---|---|---|---|---|---|---|---|---|---|",
]


def table_row(task: str, source: str, r: dict, original: dict) -> str:
    """One markdown row for `run`'s result `r`; the original's figure from `original` or "-"."""
    anchor = original_s_per_episode(original, task)
    speed = f"{anchor / r['s_per_episode']:.1f}x" if anchor else "-"
    episodes = len(r["s_episodes"]) if "s_episodes" in r else "-"
    return (
        f"| {task} | {source} | {r['success']:.2f} | {episodes} | {r['steps']:.1f} | {r['s_per_reset']:.3f} | "
        f"{r['s_per_step']:.3f} | {r['s_per_episode']:.3f} | {f'{anchor:.2f}' if anchor else '-'} | {speed} |"
    )


def header_lines(command: str, episodes: int | str, original: dict, original_path: str | Path | None) -> list[str]:
    """The lines above the table: command, this machine, and where the original's figures are from."""
    return [
        f"Command: `{command}`",
        f"Machine: {cpu_model()}, Python {platform.python_version()}, "
        f"{episodes} oracle episodes per row (train seeds 0, 2, ...), 480 Hz physics.",
        original_note(original, original_path),
        "",
        *TABLE_HEADER,
    ]


def run(task: str, source: str, episodes: int) -> dict:
    import gymnasium as gym

    import lerobot_transporter.envs  # noqa: F401
    from lerobot_transporter.envs import gym_id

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
        "s_episodes": [float(t) for t in ep_times],
    }


def main(argv: list[str] | None = None) -> None:
    from lerobot_transporter.envs import TASKS

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="*", default=sorted(TASKS), help="task names (default: all registered)")
    ap.add_argument("--episodes", type=int, default=3, help="oracle episodes per task and source")
    ap.add_argument("--sources", nargs="*", default=["cameras", "orthographic"], help="heightmap sources")
    ap.add_argument(
        "--original",
        default=str(DEFAULT_ORIGINAL),
        help="JSON with the original Ravens' side-by-side seconds per episode (default: %(default)s)",
    )
    ap.add_argument("--out", default=None, help="also write the markdown table here")
    args = ap.parse_args(argv)

    original = load_original(args.original)
    command = f"python benchmarks/sim_speed.py {' '.join(argv if argv is not None else sys.argv[1:])}".strip()
    lines = header_lines(command, args.episodes, original, args.original)
    print("\n".join(lines), flush=True)
    for task in args.tasks:
        for source in args.sources:
            line = table_row(task, source, run(task, source, args.episodes), original)
            lines.append(line)
            print(line, flush=True)
    if args.out:
        with open(args.out, "w") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
