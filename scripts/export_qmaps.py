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

Beside each figure, docs/qmaps/<task>.json (the sidecar, lerobot_transporter/viz/sidecar.py)
holds the numbers its titles show (per step: pick Q max, place rotation bin and angle, the
SE(3) place; the total reward and outcome), the seed and heightmap source, what made the
Q-maps (checkpoint path, sha256 of its weights, its config and training run) and the
command and git commit that drew it. The titles are drawn from those same values.
"""

from __future__ import annotations

import argparse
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


def rounded(values: dict, digits: int = 6) -> dict:
    """``values`` with floats rounded (the sidecar keeps numbers readable; captions are made after)."""
    return {k: round(v, digits) if isinstance(v, float) else rounded(v, digits) if isinstance(v, dict) else v
            for k, v in values.items()}


def policy_record(policy, path: str | None, label: str) -> dict:
    """What made the figure's Q-maps: the checkpoint as given, the sha256 of its weights file
    (and of the loaded state dict, whatever the source), the config fields that size the
    model and, for a lerobot-train checkpoint, its training run."""
    import hashlib
    import json

    digest = hashlib.sha256()
    for key, tensor in sorted(policy.state_dict().items()):
        digest.update(key.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    c = policy.config
    rec = {"label": label, "path": path, "random_init": path is None, "state_dict_sha256": digest.hexdigest(),
           "config": {k: getattr(c, k, None) for k in ("type", "width_divisor", "n_rotations", "crop_size",
                                                       "place_head", "attention_padding", "transport_query")}}
    rec["config"]["image_shape"] = list(getattr(c, "image_shape", ()) or ())
    folder = Path(path) if path else None
    if folder is not None and (folder / "model.safetensors").is_file():
        from lerobot_transporter.viz.sidecar import sha256

        rec["model_sha256"] = sha256(folder / "model.safetensors")
        if (folder / "train_config.json").is_file():
            t = json.loads((folder / "train_config.json").read_text())
            ds = t.get("dataset") or {}
            eps = ds.get("episodes")
            rec["train"] = {"dataset_repo_id": ds.get("repo_id"), "dataset_root": ds.get("root"),
                            "episodes": len(eps) if eps is not None else None, "steps": t.get("steps"),
                            "batch_size": t.get("batch_size"), "seed": t.get("seed"),
                            "output_dir": t.get("output_dir")}
    return rec


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if (args.policy_path is None) == (not args.random_init):
        build_parser().error("give exactly one of --policy.path and --random-init")
    import gymnasium as gym
    import torch

    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.viz import sidecar
    from lerobot_transporter.viz.export import (
        height_max_mm,
        panel_numbers,
        qmap_panel,
        result_panel,
        save_png,
        stack_rows,
    )
    from lerobot_transporter.viz.qmaps import compute_qmaps_single
    from lerobot_transporter.viz.wrapper import load_policy, split_observation

    made = sidecar.made_by("scripts/export_qmaps.py", argv)  # once, before any figure changes the tree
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
    policy_rec = policy_record(policy, args.policy_path, label)
    written = []
    for task in args.tasks:
        env = gym.make(gym_id(task), heightmap_source=args.heightmap_source, split="test")
        try:
            obs, _ = env.reset(seed=args.seed)
            rows, numbers = [], []
            total = 0.0
            for t in range(args.steps):
                color, height, _, _ = split_observation(obs)
                q = compute_qmaps_single(policy, color, height)
                row = {"step": t, **panel_numbers(height, q)}
                if getattr(policy.config, "place_head", "se2") == "se3":
                    row["se3"] = sidecar.se3_numbers(q.action)
                row = rounded(row)
                rows.append(qmap_panel(color, height, q, title=sidecar.qmap_row_title(task, args.seed, t, label,
                                                                                       row.get("se3")),
                                       titles=sidecar.qmap_panel_titles(row)))
                obs, reward, terminated, truncated, info = env.step(q.action)
                total += float(reward)
                row["reward"] = round(float(reward), 6)
                numbers.append(row)
                if terminated or truncated:
                    break
            color, height, _, _ = split_observation(obs)
            result = rounded({"steps": t + 1, "total_reward": total, "success": bool(info.get("is_success")),
                              "height_max_mm": height_max_mm(height)})
            record = {"kind": "qmaps", "task": task, "env_id": gym_id(task), "seed": args.seed,
                      "heightmap_source": args.heightmap_source, "env_split": "test", "policy": policy_rec,
                      "rows": numbers, "result": result}
            record["captions"] = sidecar.qmap_captions(record)
            titles = record["captions"]
            rows.append(result_panel(color, height, titles["result"], (titles["colour"], titles["height"])))
        finally:
            env.close()
        path = save_png(stack_rows(rows), args.out_dir / f"{task}.png")
        sidecar.write_sidecar(path, {**record, "made_by": made})
        written.append(path)
        print(f"wrote {path} and {sidecar.sidecar_path(path).name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
