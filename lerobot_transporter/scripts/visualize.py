"""ravens-viz: rerun visualisation of Transporter pick / place Q-maps, live or from a dataset.

Live: run a policy checkpoint (or the scripted oracle) in a Ravens env for N episodes::

    ravens-viz --policy.path outputs/train/checkpoints/last/pretrained_model \\
        --task block-insertion --episodes 3
    ravens-viz --oracle --task towers-of-hanoi --mode spawn

Replay: a recorded LeRobot dataset episode, its actions drawn on the maps (and, with
--policy.path, the policy's Q-maps on those frames)::

    ravens-viz --dataset-root data/ravens_block_insertion --episode 0 \\
        [--policy.path outputs/train/checkpoints/last/pretrained_model]

--mode: save (an .rrd file; `rerun file.rrd` opens it), spawn (a viewer window), serve (gRPC
server + web viewer), auto (default: spawn with a display, else save). Entity paths are
listed in lerobot_transporter/viz/rerun_log.py and the README.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path

from lerobot_transporter.schema import SPLITS
from lerobot_transporter.scripts import DeprecatedAlias

log = logging.getLogger("ravens-viz")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="ravens-viz", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy.path", "--policy-path", dest="policy_path", default=None,
                    help="TransporterPolicy checkpoint: a local directory (e.g. .../checkpoints/last/pretrained_model) "
                         "or a Hugging Face Hub id")
    ap.add_argument("--oracle", action="store_true", help="live: run the scripted oracle instead of a policy")
    ap.add_argument("--task", default=None, help="live: task name (default block-insertion)")
    ap.add_argument("--episodes", type=int, default=1, help="live: number of episodes")
    ap.add_argument("--seed", type=int, default=1000,
                    help="live: seed of the first episode (then +1; lerobot-eval's default seeds start at 1000)")
    ap.add_argument("--heightmap-source", choices=["cameras", "orthographic"], default="cameras",
                    help="live: fused RGB-D cameras (the paper's) or one orthographic render (fast)")
    ap.add_argument("--include-cameras", action="store_true", help="live: also log the raw camera images")
    ap.add_argument("--split", choices=SPLITS, default="test",
                    help="live: env object split (as lerobot-eval's default env config: test)")
    ap.add_argument("--env-mode", dest="split", choices=SPLITS, action=DeprecatedAlias, new_flag="--split",
                    help=argparse.SUPPRESS)
    ap.add_argument("--dataset-root", type=Path, default=None, help="replay: local LeRobot dataset directory")
    ap.add_argument("--repo-id", default=None,
                    help="replay: dataset repo id (with --dataset-root: its name; alone: a Hub dataset)")
    ap.add_argument("--episode", type=int, default=0, help="replay: episode index")
    ap.add_argument("--pick-from-action", action="store_true",
                    help="replay with a policy: condition the place map on the recorded pick, not the policy's")
    ap.add_argument("--mode", choices=["auto", "save", "spawn", "serve"], default="auto",
                    help="save an .rrd, spawn a viewer, serve gRPC + web viewer; auto: spawn with a display, else save")
    ap.add_argument("--output", type=Path, default=None,
                    help="save: the .rrd path (default outputs/viz/<task or dataset>_<live|episode_i>.rrd)")
    ap.add_argument("--log-volume", action="store_true", help="also log the full (n_rotations, H, W) place volume")
    ap.add_argument("--device", default="cpu", help="torch device of the policy")
    ap.add_argument("--grpc-port", type=int, default=None, help="serve: gRPC port (rerun's default 9876)")
    ap.add_argument("--web-port", type=int, default=None, help="serve: web viewer port (rerun's default 9090)")
    return ap


def run_live(args, logger, policy) -> dict:
    import gymnasium as gym

    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.viz.qmaps import compute_qmaps_single
    from lerobot_transporter.viz.wrapper import RerunLoggingWrapper, split_observation

    task = args.task or "block-insertion"
    env = gym.make(gym_id(task), heightmap_source=args.heightmap_source, include_cameras=args.include_cameras,
                   split=args.split)
    env = RerunLoggingWrapper(env, logger=logger)
    results = []
    try:
        for ep in range(args.episodes):
            seed = args.seed + ep
            obs, info = env.reset(seed=seed)
            total, success, done, steps = 0.0, False, False, 0
            while not done:
                if policy is not None:
                    color, height, _, _ = split_observation(obs)
                    q = compute_qmaps_single(policy, color, height)
                    env.set_next_qmaps(q)
                    action = q.action
                else:
                    action = env.unwrapped.oracle_action()
                    if action is None:
                        logger.text("the oracle has no action: episode stopped")
                        break
                obs, reward, terminated, truncated, info = env.step(action)
                total += float(reward)
                success = success or bool(info.get("is_success", False))
                done = terminated or truncated
                steps += 1
            results.append({"seed": seed, "steps": steps, "total_reward": total, "success": success})
            log.info("episode %d (seed %d): %d steps, total reward %.3f, success %s", ep, seed, steps, total, success)
    finally:
        env.close()
    return {"episodes": results}


def run_replay(args, logger, policy) -> dict:
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_transporter import schema
    from lerobot_transporter.viz.qmaps import action_to_pixels, compute_qmaps_single

    root = args.dataset_root
    repo_id = args.repo_id or f"local/{Path(root).name}"
    ds = LeRobotDataset(repo_id, root=root, episodes=[args.episode])
    cams = [c for c in schema.CAMERA_NAMES if schema.camera_color_feature(c) in ds.features]
    logger.begin_episode(f"dataset {repo_id} episode {args.episode}")
    n = 0
    for i in range(len(ds)):
        item = ds[i]
        if int(item["episode_index"]) != args.episode:
            continue
        done = bool(np.asarray(item.get("next.done", False)).reshape(-1)[0])
        action = None if done else item[schema.FEATURE_ACTION].numpy()
        color = item[schema.FEATURE_COLOR]
        height = item[schema.FEATURE_HEIGHTMAP].numpy()
        q = None
        if policy is not None:
            pick = action_to_pixels(action).pick_pixel if (args.pick_from_action and action is not None) else None
            q = compute_qmaps_single(policy, color, height, pick_pixel=pick)
        reward = float(np.asarray(item["next.reward"]).reshape(-1)[0]) if "next.reward" in item else None
        success = bool(np.asarray(item["next.success"]).reshape(-1)[0]) if "next.success" in item else None
        cameras = {c: item[schema.camera_color_feature(c)] for c in cams}
        depths = {c: item[schema.camera_depth_feature(c)].numpy() for c in cams
                  if schema.camera_depth_feature(c) in item}
        logger.log_step(color, height, action=action, qmaps=q, cameras=cameras, depths=depths,
                        reward=reward, success=success)
        n += 1
    if n == 0:
        raise SystemExit(f"ravens-viz: episode {args.episode} has no frames in {root or repo_id}")
    return {"frames": n}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    replay = args.dataset_root is not None or args.repo_id is not None
    if not replay and args.policy_path is None and not args.oracle:
        build_parser().error("live mode needs --policy.path or --oracle (or --dataset-root/--repo-id to replay)")
    if replay and args.oracle:
        build_parser().error("--oracle is for live runs; a replay draws the recorded actions")

    import torch

    torch.set_num_threads(max(1, min(4, os.cpu_count() or 1)))
    from lerobot_transporter.viz.rerun_log import QMapLogger, resolve_mode
    from lerobot_transporter.viz.wrapper import load_policy

    policy = load_policy(args.policy_path, args.device) if args.policy_path else None
    mode = resolve_mode(args.mode)
    output = args.output
    if mode == "save" and output is None:
        name = (f"{(args.repo_id or Path(args.dataset_root).name).replace('/', '_')}_episode_{args.episode}"
                if replay else f"{args.task or 'block-insertion'}_live")
        output = Path("outputs/viz") / f"{name}.rrd"
    logger = QMapLogger.open(mode, output, log_volume=args.log_volume, grpc_port=args.grpc_port,
                             web_port=args.web_port)
    t0 = time.perf_counter()
    try:
        result = run_replay(args, logger, policy) if replay else run_live(args, logger, policy)
    finally:
        logger.close()
    log.info("logged %d steps in %.1f s", logger.step, time.perf_counter() - t0)
    if mode == "save":
        log.info("wrote %s (open it with: rerun %s)", output, output)
    elif mode == "serve":
        log.info("serving at %s; Ctrl-C to stop", getattr(logger, "uri", "?"))
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass
    del result
    return 0


if __name__ == "__main__":
    sys.exit(main())
