"""Dataset card (README.md) of a recorded Ravens dataset, through LeRobot's own card template."""

from __future__ import annotations

from pathlib import Path

from ..cards import BIBTEX, LICENSE, PAPER, URL, hub_tags, recording_info
from .writer import read_manifest

__all__ = ["BIBTEX", "LICENSE", "PAPER", "URL", "build_card", "card_description", "card_kwargs", "card_tags",
           "write_card"]

UNITS = {
    "observation.images.color": "fused top-down colour map, uint8 RGB, lossless PNG; row along +y, col along +x, 3.125 mm/pixel",
    "observation.heightmap": "height above the table, float32 **millimetres**, (320, 160) array, exact",
    "action": "pick position (m) + quaternion xyzw, place position (m) + quaternion xyzw, world frame",
    "next.reward": "reward returned by the step taken from this frame (0 on the final frame)",
    "next.done": "True on the episode's final frame (the final observation, no action taken from it)",
    "next.success": "info['is_success'] after this frame's step (final frame: the episode outcome)",
    "gt.object_poses": "ground truth: per object x, y, z (m) + quaternion xyzw, padded with zeros",
    "gt.object_sizes": "ground truth: per object size x, y, z (m), padded with zeros",
    "gt.object_mask": "ground truth: True for real objects, False for padding",
    "gt.object_ids": "ground truth: PyBullet body id, -1 for padding",
}


def _unit(key: str) -> str:
    if key in UNITS:
        return UNITS[key]
    if key.startswith("observation.images."):
        return "raw camera colour, uint8 RGB 640x480, lossless PNG"
    if key.startswith("observation.depth_"):
        return "raw camera depth, float32 millimetres, lossless depth image"
    return ""


def card_description(root: str | Path) -> str:
    """Markdown: task, seeds, counts, features with units, the commands that made the dataset."""
    import json

    root = Path(root)
    m = read_manifest(root)
    info = json.loads((root / "meta/info.json").read_text())
    ident = m["identity"] if m else {}
    eps = m.get("episodes", []) if m else []
    seeds = [e["ravens/seed"] for e in eps]
    n_success = sum(1 for e in eps if e["ravens/success"])
    task = ident.get("task", "?")
    rec = recording_info(root)
    lines = [
        f"Oracle demonstrations of the Ravens task **{task}** "
        f"(\"{ident.get('task_description', '')}\"), recorded with lerobot-transporter "
        "(Transporter Networks / Ravens as a LeRobot plugin). One frame per pick-and-place step, "
        "plus the final observation.",
        "",
        f"- task: `{task}` (gymnasium id `ravens/{task}-v1`, LeRobot `--env.type=ravens --env.task={task}`)",
        f"- episodes: {info['total_episodes']}, frames: {info['total_frames']}, fps: {info['fps']}",
        f"- seed split: `{ident.get('seed_split')}` (env object split `split={ident.get('seed_split')}`), "
        f"seeds {ident.get('first_seed')} + 2 i; recorded seeds {min(seeds) if seeds else '-'} .. {max(seeds) if seeds else '-'}",
        f"- heightmap source: `{ident.get('heightmap_source')}`, raw cameras: {ident.get('include_cameras')}",
        "- per-episode metadata: columns `ravens/seed`, `ravens/split`, `ravens/total_reward`, "
        "`ravens/success`, `ravens/source`, `ravens/operator` of `meta/episodes/`",
        "",
        "| feature | dtype | shape | units |",
        "|---|---|---|---|",
    ]
    for key, ft in info["features"].items():
        if key in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
            continue
        lines.append(f"| `{key}` | {ft['dtype']} | {tuple(ft['shape'])} | {_unit(key)} |")
    cmds = m.get("commands", []) if m else []
    if cmds:
        lines += ["", "Made with:", "", "```bash", *cmds, "```"]
    lines += ["", "Results (the recorded episodes):", "",
              f"- oracle successes (total reward > 0.99): {n_success} of {len(eps)}"
              + ("" if ident.get("keep_failures") else " (failures are not kept)")
              + (f"; mean total reward {rec['mean_total_reward']:.3f} (1 = solved)" if rec.get("episodes") else "")]
    lines += ["", f"License: Apache-2.0 (`{LICENSE}`). Tags: " + ", ".join(f"`{t}`" for t in card_tags(root)) + "."]
    return "\n".join(lines)


def card_tags(root: str | Path) -> list[str]:
    """The Hub tags of a recorded dataset: ``lerobot``, ``ravens``, ``transporter``, its task,
    ``lerobot-transporter`` (LeRobot's card adds ``LeRobot``)."""
    return hub_tags(recording_info(root).get("task"), ["lerobot-transporter"])


def build_card(root: str | Path, repo_id: str | None = None, tags: list[str] | None = None):
    """LeRobot's ``DatasetCard`` filled with this dataset's description."""
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.utils import create_lerobot_dataset_card

    meta = LeRobotDatasetMetadata(repo_id or "local/dataset", root=root)
    return create_lerobot_dataset_card(
        tags=tags or card_tags(root),
        dataset_info=meta.info,
        license=LICENSE,
        repo_id=repo_id,
        **card_kwargs(root),
    )


def card_kwargs(root: str | Path) -> dict:
    return {"dataset_description": card_description(root), "url": URL, "paper": PAPER, "citation_bibtex": BIBTEX}


def write_card(root: str | Path, repo_id: str | None = None) -> Path:
    """Write ``root/README.md`` (the card LeRobot's ``push_to_hub`` would push)."""
    card = build_card(root, repo_id)
    path = Path(root) / "README.md"
    path.write_text(str(card))
    return path
