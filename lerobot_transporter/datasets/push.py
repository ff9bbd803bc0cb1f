"""Push a recorded dataset to the Hugging Face Hub with LeRobot's own ``push_to_hub``."""

from __future__ import annotations

from pathlib import Path

from .card import LICENSE, card_kwargs, card_tags
from .writer import RecordingRefused, read_manifest, repair


def push_dataset(root: str | Path, repo_id: str, private: bool = False) -> None:
    """Upload ``root`` as ``repo_id`` (dataset repo, tagged ``v3.0``) with its dataset card.

    The dataset is first rolled back to its last commit (no partial file is ever uploaded).
    Needs a write token (``HF_TOKEN`` or ``hf auth login``).
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = Path(root)
    manifest = read_manifest(root)
    if manifest is None:
        raise RecordingRefused(f"{root} is not a dataset recorded by this tool")
    repair(root, manifest)
    if "/" not in repo_id or repo_id.startswith("local/"):
        raise RecordingRefused(f"--repo-id {repo_id!r}: pushing needs a Hub id '<user or org>/<name>'")
    ds = LeRobotDataset(repo_id, root=root)
    ds.push_to_hub(tags=card_tags(root), private=private, license=LICENSE, tag_version=True, **card_kwargs(root))
