"""Push a trained (and evaluated) checkpoint to the Hub with LeRobot's own push.

``lerobot-train --policy.push_to_hub=true`` pushes at the end of training, before any
``lerobot-eval``, so its model card has no results. This pushes a checkpoint folder
(``.../checkpoints/<step>/pretrained_model``) the same way, through LeRobot's
``PreTrainedPolicy.push_model_to_hub`` (weights, config, train config, the model card of
policy/card.py) and the processors' ``push_to_hub``, with a ``lerobot-eval`` result
(``eval_info.json``) as the card's results::

    .venv/bin/python -m lerobot_transporter.policy.hub \\
        --policy.path outputs/train/<run>/checkpoints/last/pretrained_model \\
        --repo-id <user>/<name> --eval-info outputs/eval/<run>/eval_info.json

Needs a write token (``HF_TOKEN`` or ``hf auth login``). ``--card-only`` just rewrites the
folder's README.md (no network).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def load_checkpoint(pretrained_dir: str | Path):
    """(policy, train config or None, dataset metadata or None) of a checkpoint folder."""
    from lerobot.configs.train import TRAIN_CONFIG_NAME, TrainPipelineConfig

    from .modeling_transporter import TransporterPolicy

    folder = Path(pretrained_dir)
    policy = TransporterPolicy.from_pretrained(str(folder))
    cfg = TrainPipelineConfig.from_pretrained(str(folder)) if (folder / TRAIN_CONFIG_NAME).is_file() else None
    meta = None
    root = getattr(getattr(cfg, "dataset", None), "root", None)
    if root and (Path(root) / "meta" / "info.json").is_file():
        from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

        meta = LeRobotDatasetMetadata(cfg.dataset.repo_id, root=root)
    policy._card_dataset_meta = meta
    return policy, cfg, meta


def write_card(pretrained_dir: str | Path, eval_info: dict | None = None, repo_id: str | None = None) -> Path:
    """Rewrite ``pretrained_dir/README.md`` from the folder's config, train config and dataset."""
    from .card import build_model_card

    policy, cfg, meta = load_checkpoint(pretrained_dir)
    card = build_model_card(policy.config, cfg=cfg, dataset_meta=meta, eval_info=eval_info,
                            repo_id=repo_id or policy.config.repo_id, config_path=repo_id or str(pretrained_dir))
    path = Path(pretrained_dir) / "README.md"
    card.save(str(path))
    return path


def push_checkpoint(pretrained_dir: str | Path, repo_id: str, eval_info: dict | None = None,
                    private: bool | None = None) -> None:
    """What ``lerobot-train`` does at the end of a pushed run, for an existing checkpoint folder:
    ``policy.push_model_to_hub(cfg, dataset_meta=...)``, then both processors' ``push_to_hub``."""
    from lerobot.processor import PolicyProcessorPipeline

    policy, cfg, meta = load_checkpoint(pretrained_dir)
    if cfg is None:
        raise FileNotFoundError(f"{pretrained_dir}: no train_config.json (not a lerobot-train checkpoint)")
    for c in (policy.config, cfg.policy):
        c.repo_id = repo_id
        if private is not None:
            c.private = private
    policy.card_eval_info = eval_info
    policy.push_model_to_hub(cfg, dataset_meta=meta)
    for name in ("policy_preprocessor.json", "policy_postprocessor.json"):
        if (Path(pretrained_dir) / name).is_file():
            PolicyProcessorPipeline.from_pretrained(str(pretrained_dir), config_filename=name).push_to_hub(repo_id)


def main(argv: list[str] | None = None) -> int:
    from .card import read_eval_info

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy.path", "--policy-path", dest="policy_path", required=True,
                    help="checkpoint folder (.../pretrained_model)")
    ap.add_argument("--repo-id", help="<user>/<name> on the Hub (needed unless --card-only)")
    ap.add_argument("--eval-info", help="lerobot-eval's eval_info.json: the card's results")
    ap.add_argument("--private", action="store_true")
    ap.add_argument("--card-only", action="store_true", help="only rewrite the folder's README.md")
    args = ap.parse_args(argv)
    eval_info = read_eval_info(args.eval_info)
    if args.card_only:
        print(write_card(args.policy_path, eval_info, args.repo_id))
        return 0
    if not args.repo_id or "/" not in args.repo_id:
        ap.error("--repo-id <user>/<name> is needed to push")
    push_checkpoint(args.policy_path, args.repo_id, eval_info, private=args.private or None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
