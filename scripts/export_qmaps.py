"""Export PNG figures of a Transporter checkpoint's pick / place Q-maps (docs/qmaps/<task>.png).

For each task: reset the env with the given seed and, for the first --steps decision steps,
draw the colour map, the height map, the pick Q-map with the chosen pick, the place Q-map
(max over rotations) with the chosen place and rotation arrow, and the per-rotation place
scores (see lerobot_transporter/viz/export.py). The policy's action is executed between
rows. Example::

    .venv/bin/python scripts/export_qmaps.py \\
        --policy.path outputs/quickstart/train/checkpoints/last/pretrained_model \\
        --tasks block-insertion --steps 2

--random-init draws an untrained tiny model instead (a smoke test; the title says so).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy.path", "--policy-path", dest="policy_path", default=None,
                    help="TransporterPolicy checkpoint directory or Hub id")
    ap.add_argument("--random-init", action="store_true", help="untrained tiny model (smoke test only)")
    ap.add_argument("--tasks", nargs="+", default=["block-insertion"], help="task names")
    ap.add_argument("--seed", type=int, default=1000, help="env seed")
    ap.add_argument("--steps", type=int, default=1, help="decision steps per task (one figure row each)")
    ap.add_argument("--heightmap-source", choices=["cameras", "orthographic"], default="cameras")
    ap.add_argument("--out-dir", type=Path, default=Path("docs/qmaps"), help="output directory")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if (args.policy_path is None) == (not args.random_init):
        build_parser().error("give exactly one of --policy.path and --random-init")
    import gymnasium as gym
    import torch

    from lerobot_transporter import geometry
    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.viz.export import qmap_panel, result_panel, save_png, stack_rows
    from lerobot_transporter.viz.qmaps import compute_qmaps_single
    from lerobot_transporter.viz.wrapper import load_policy, split_observation

    torch.set_num_threads(max(1, min(4, os.cpu_count() or 1)))
    if args.random_init:
        from lerobot_transporter.policy import TransporterConfig
        from lerobot_transporter.policy.modeling_transporter import TransporterPolicy

        torch.manual_seed(0)
        policy = TransporterPolicy(TransporterConfig(n_rotations=12, width_divisor=16, augment=False, device="cpu"))
        policy.eval()
        label = "UNTRAINED tiny model (smoke test)"
    else:
        policy = load_policy(args.policy_path)
        label = str(args.policy_path)
    written = []
    for task in args.tasks:
        env = gym.make(gym_id(task), heightmap_source=args.heightmap_source, split="test")
        try:
            obs, _ = env.reset(seed=args.seed)
            rows = []
            total = 0.0
            for t in range(args.steps):
                color, height, _, _ = split_observation(obs)
                q = compute_qmaps_single(policy, color, height)
                title = f"{task}, seed {args.seed}, step {t}: {label}"
                if getattr(policy.config, "place_head", "se2") == "se3":
                    roll, pitch, _yaw = (math.degrees(v) for v in geometry.euler_from_quat(q.action[10:14]))
                    title += f"; SE(3) place z {1000 * q.action[9]:.0f} mm, roll {roll:.0f}, pitch {pitch:.0f} deg"
                rows.append(qmap_panel(color, height, q, title=title))
                obs, reward, terminated, truncated, info = env.step(q.action)
                total += float(reward)
                if terminated or truncated:
                    break
            color, height, _, _ = split_observation(obs)
            done = "success" if info.get("is_success") else "not solved"
            rows.append(result_panel(color, height, f"after {t + 1} step(s): total reward {total:.2f} ({done})"))
        finally:
            env.close()
        path = save_png(stack_rows(rows), args.out_dir / f"{task}.png")
        written.append(path)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
