"""Does a trained policy fit its demonstrations, step by step? Teacher-forced agreement with the oracle.

Replays oracle episodes (the recorded demos' own seeds with ``--split train``, or unseen test
seeds) and, at every step, asks the policy for its action on the oracle's state, then executes
the *oracle's* action, so the episode stays on the demonstrated trajectory whatever the policy
would have done. Per step index it counts:

* ``pick on the oracle's object``: the policy's pick point lies on the body the oracle picks
  (top-down segmentation within the suction cup's radius, ``failure_analysis.bodies_near``);
* ``placed within <r> mm``: where the policy's pick and place would put that object (its pose
  moved by place * pick^-1, so a pick elsewhere on the object is not counted against the place)
  lies within ``--place-radius-mm`` of where the oracle's would (only where the pick is on the
  oracle's object);
* the median distance of the pick point from the oracle's, and of the placed object from the
  oracle's placement.

On a multi-step task this separates a policy that cannot fit its training states (low
agreement with ``--split train``) from one that fits them and fails to generalise (high on
train, low on test), without the compounding of a closed-loop rollout. Multi-object tasks with
several right answers (any block first, any kit hole) read low by construction; the probe is
meant for tasks whose next action is unique, as towers-of-hanoi's and stack-block-pyramid's.

    python benchmarks/teacher_forced.py --checkpoint <pretrained_model> --task towers-of-hanoi \\
        --split train --episodes 10 --out benchmarks/results/failures/teacher_forced_hanoi_train.md
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from failure_analysis import bodies_near, check_args, policy_action, write_report  # noqa: E402


def run_episodes(args) -> list[dict]:
    import gymnasium as gym
    import numpy as np

    from lerobot_transporter.datasets.recorder import seed_for
    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.envs.tasks.base import TASK_BOUNDS
    from lerobot_transporter.geometry import pose_invert, pose_multiply
    from lerobot_transporter.schema import PIXEL_SIZE, decode_action
    from lerobot_transporter.viz.wrapper import load_policy

    policy = load_policy(str(args.checkpoint), device=args.device)
    env = gym.make(gym_id(args.task), heightmap_source=args.heightmap_source,
                   split="train" if args.split == "train" else "test")
    episodes = []
    try:
        for i in range(args.episodes):
            # the recorder's train seeds, or lerobot-eval's test seeds
            seed = seed_for("train", i) if args.split == "train" else args.seed + i
            obs, _ = env.reset(seed=seed)
            policy.reset()
            ep = {"seed": seed, "steps": []}
            done = False
            while not done:
                u = env.unwrapped
                oracle = u.oracle_action()
                if oracle is None:
                    break
                pick, place = decode_action(policy_action(policy, obs))
                o_pick, o_place = decode_action(np.asarray(oracle))
                seg = u.render_oracle()[2]
                movable = set(u.world.movable_bodies())
                target = bodies_near(seg, TASK_BOUNDS, PIXEL_SIZE, o_pick.position[:2], radius=0) & movable
                under = bodies_near(seg, TASK_BOUNDS, PIXEL_SIZE, pick.position[:2]) & movable
                on_object = bool(under & target)
                # where each pick-and-place would put the oracle's object: place * pick^-1 * object
                obj = u.world.get_pose(min(target)) if target else (o_pick.position, o_pick.quaternion)

                def placed(pk, pl, obj=obj):
                    return pose_multiply((pl.position, pl.quaternion),
                                         pose_multiply(pose_invert((pk.position, pk.quaternion)), obj))[0]

                place_mm = 1000 * float(np.linalg.norm(placed(pick, place)[:2] - placed(o_pick, o_place)[:2]))
                ep["steps"].append({
                    "pick_on_object": on_object,
                    "place_ok": on_object and place_mm <= args.place_radius_mm,
                    "pick_mm": 1000 * float(np.linalg.norm(pick.position[:2] - o_pick.position[:2])),
                    "place_mm": place_mm,
                })  # fmt: skip
                obs, _, terminated, truncated, _ = env.step(oracle)
                done = terminated or truncated
            episodes.append(ep)
            print(json.dumps(ep), flush=True)
    finally:
        env.close()
    return episodes


def summarize(episodes: list[dict]) -> dict:
    by_step: dict[int, list[dict]] = defaultdict(list)
    for ep in episodes:
        for k, step in enumerate(ep["steps"]):
            by_step[k].append(step)

    def row(steps: list[dict]) -> dict:
        return {"n": len(steps), "pick_on_object": sum(s["pick_on_object"] for s in steps),
                "place_ok": sum(s["place_ok"] for s in steps),
                "pick_mm": round(statistics.median(s["pick_mm"] for s in steps), 1),
                "place_mm": round(statistics.median(s["place_mm"] for s in steps), 1)}  # fmt: skip

    every = [s for ep in episodes for s in ep["steps"]]
    return {"episodes": len(episodes), "by_step": {k: row(v) for k, v in sorted(by_step.items())},
            "all": row(every) if every else None}


def markdown(summary: dict, args, cpu: str) -> str:
    seeds = "the demos' own train seeds" if args.split == "train" else f"test seeds {args.seed}+"
    lines = [f"# Teacher-forced agreement with the oracle: {args.task}", "", f"`{args.command}`", "",
             f"Checkpoint `{args.checkpoint}`; {summary['episodes']} oracle episodes ({seeds}, "
             f"{args.heightmap_source} heightmaps); at every step the policy acts on the oracle's state and "
             f"the oracle's action is executed. CPU: {cpu}.", "",
             f"| step | states | pick on the oracle's object | and placed within {args.place_radius_mm:g} mm | "
             "median distance: pick point / placed object (mm) |", "|---|---|---|---|---|"]  # fmt: skip
    rows = [(str(int(k) + 1), r) for k, r in summary["by_step"].items()]
    if summary["all"]:
        rows.append(("all", summary["all"]))
    for name, r in rows:
        lines.append(f"| {name} | {r['n']} | {r['pick_on_object']} | {r['place_ok']} | {r['pick_mm']} / {r['place_mm']} |")
    return "\n".join(lines + [""])


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, required=True, help="a pretrained_model directory")
    ap.add_argument("--task", required=True)
    ap.add_argument("--split", choices=["train", "test"], default="train",
                    help="train: the recorder's train seeds (demo i is episode i); test: seeds --seed+")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1000, help="first test seed (lerobot-eval's), with --split test")
    ap.add_argument("--place-radius-mm", type=float, default=10.0,
                    help="placed-object distance counted as agreeing (10: the tasks' 1 cm position tolerance)")
    ap.add_argument("--heightmap-source", default="orthographic", choices=["cameras", "orthographic"])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", type=Path, default=None, help="markdown report (a .json with every step beside it)")
    return ap


def main(argv=None) -> None:
    from lerobot_transporter.machine import cpu_model

    ap = build_parser()
    args = ap.parse_args(argv)
    check_args(ap, args)
    args.command = "python benchmarks/teacher_forced.py " + " ".join(argv if argv is not None else sys.argv[1:])
    episodes = run_episodes(args)
    summary = summarize(episodes)
    write_report(args.out, markdown(summary, args, cpu_model()), summary, episodes)


if __name__ == "__main__":
    main()
