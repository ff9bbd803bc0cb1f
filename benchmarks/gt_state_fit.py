"""How well a GT-State MLP checkpoint fits its own training demos: the mode of its mixture
against the demo's pick, place and place yaw, on every executed frame of a recording.

A policy that fails on test episodes either never fitted its demos (an optimisation or
representation problem: the errors are large here too) or fitted them and does not generalise
(small errors here, large ones on test seeds: ``benchmarks/failure_analysis.py``). Errors are
medians over the frames, without augmentation and with one random draw of the training
augmentation (the distribution the model was trained on)::

    python benchmarks/gt_state_fit.py \\
        --checkpoint outputs/sample_efficiency/block-insertion/gt-state-mlp-cpu_n100_seed1000/train/checkpoints/005000/pretrained_model \\
        --root outputs/sample_efficiency/block-insertion/demos_state
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def frame_arrays(root: Path, episodes: int | None = None):
    """(state (F, 14 N), action (F, 14)) float32 tensors of the executed frames (``next.done``
    false) of a LeRobot recording with ``observation.environment_state``; ``episodes``: only the
    first ones."""
    import numpy as np
    import pandas as pd
    import torch

    files = sorted(root.glob("data/*/*.parquet"))
    if not files:
        raise SystemExit(f"gt_state_fit: {root} has no data/*/*.parquet (expected a LeRobot dataset root)")
    df = pd.concat([pd.read_parquet(f) for f in files])
    if "observation.environment_state" not in df.columns:
        raise SystemExit(f"gt_state_fit: {root} has no observation.environment_state (record it with "
                         "`ravens-record --include-state`)")
    if episodes is not None:
        df = df[df["episode_index"] < episodes]
    df = df[~df["next.done"].map(lambda v: bool(np.asarray(v).reshape(-1)[0]))]
    state = torch.tensor(np.stack(df["observation.environment_state"].values), dtype=torch.float32)
    action = torch.tensor(np.stack(df["action"].values), dtype=torch.float32)
    return state, action


def fit_errors(policy, split: dict, targets: dict) -> dict[str, float]:
    """Median pick / place distance [mm] and place yaw error [deg] of the mixtures' modes
    (each MLP fed the previous ones' modes, as at inference) against ``targets``."""
    import torch

    from lerobot_transporter.baselines import state_labels as sl

    cfg = policy.config
    out = policy.values_from_features(policy.features(split), "mode")
    pick = 1000 * torch.hypot(out["pick_x"] - targets["pick_x"], out["pick_y"] - targets["pick_y"])
    place = 1000 * torch.hypot(out["place_x"] - targets["place_x"], out["place_y"] - targets["place_y"])
    yaw = torch.rad2deg(sl.wrap((out["yaw"] - targets["yaw"]) / cfg.angle_scale)).abs()
    return {"pick_mm": round(float(pick.median()), 1), "place_mm": round(float(place.median()), 1),
            "yaw_deg": round(float(yaw.median()), 1)}


def measure(policy, state, action, seed: int = 0) -> dict:
    import torch

    from lerobot_transporter.baselines import state_labels as sl

    cfg = policy.config
    policy.eval()
    with torch.no_grad():
        split = sl.split_state(state)
        plain = fit_errors(policy, split, sl.action_targets(action, None, None, None, cfg.angle_scale))
        gen = torch.Generator().manual_seed(seed)
        centre = sl.workspace_centre(cfg.bounds)
        angle, trans = sl.sample_augmentation(action[:, 0:2], action[:, 7:9], cfg.bounds, cfg.aug_rotation_std,
                                              cfg.aug_translation_std, generator=gen)
        aug = fit_errors(policy, sl.augment_state(split, angle, trans, centre),
                         sl.action_targets(action, angle, trans, centre, cfg.angle_scale))
    return {"frames": int(state.shape[0]), "training_frames": plain, "augmented": aug}


def main(argv: list[str] | None = None) -> None:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from failure_analysis import load_checkpoint

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, required=True, help="a gt_state_mlp pretrained_model directory")
    ap.add_argument("--root", type=Path, required=True, help="the recording it trained on (with --include-state)")
    ap.add_argument("--episodes", type=int, default=None, help="only the first N episodes (the ones it trained on)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the augmentation draw")
    args = ap.parse_args(argv)
    if not (args.checkpoint / "config.json").is_file():
        ap.error(f"--checkpoint: {args.checkpoint} has no config.json (expected a pretrained_model directory)")
    if json.loads((args.checkpoint / "config.json").read_text()).get("type") != "gt_state_mlp":
        ap.error(f"--checkpoint: {args.checkpoint} is not a gt_state_mlp policy")
    if args.episodes is not None and args.episodes < 1:
        ap.error(f"--episodes: expected at least 1, got {args.episodes}")
    policy = load_checkpoint(args.checkpoint, "cpu")
    state, action = frame_arrays(args.root, args.episodes)
    print(json.dumps({"checkpoint": str(args.checkpoint), **measure(policy, state, action, args.seed)}))


if __name__ == "__main__":
    main()
