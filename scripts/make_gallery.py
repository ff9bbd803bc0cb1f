"""Render the task gallery: docs/tasks/<task>.png, the fused colour map at reset and after the oracle.

    .venv/bin/python scripts/make_gallery.py                 # every task, seed 0
    .venv/bin/python scripts/make_gallery.py --tasks block-insertion --seed 2

Images come from the paper's observation path (three RGB-D cameras fused into the top-down
colour map). Each picture shows the map at reset (left) and after the oracle's last step
(right), upscaled 2x, with the task name and the oracle's total reward. Beside each picture,
docs/tasks/<task>.json (the sidecar, lerobot_transporter/viz/sidecar.py) holds the numbers
it shows (seed, steps, reward, success, heightmap source), the command and the git commit
that made it; the captions are drawn from those same values, and
tests/test_docs_figures.py re-runs block-insertion's episode against its sidecar.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2

from lerobot_transporter.envs import TASKS
from lerobot_transporter.viz import sidecar
from lerobot_transporter.viz.gallery import gallery_record, oracle_episode, render


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", nargs="*", default=list(TASKS), help="tasks to render (default: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--source", default="cameras", choices=["cameras", "orthographic"])
    ap.add_argument("--out", type=Path, default=Path("docs/tasks"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    made = sidecar.made_by("scripts/make_gallery.py", argv)  # once, before any figure changes the tree
    for task in args.tasks:
        episode = oracle_episode(task, args.seed, args.source)
        record = gallery_record(task, args.seed, args.source, episode)
        path = args.out / f"{task}.png"
        if not cv2.imwrite(str(path), render(episode["first"], episode["last"], record["captions"])):
            raise OSError(f"could not write {path}")
        sidecar.write_sidecar(path, {**record, "made_by": made})
        print(f"{path}: {episode['steps']} oracle steps, total reward {episode['total_reward']:.3f}", flush=True)


if __name__ == "__main__":
    main()
