"""What the dataset card and the model card share: license, tags, paper, citation, and the
reading of a recorded dataset's manifest (task, heightmap source, the commands that made it).

Both cards carry the task, the commands that made the artefact (``ravens-record`` /
``lerobot-train``), its results, the license (Apache-2.0, the project's LICENSE) and the tags
``lerobot``, ``ravens``, ``transporter`` plus the task's name.
"""

from __future__ import annotations

from pathlib import Path

LICENSE = "apache-2.0"  # the project's LICENSE (Apache License 2.0), as a Hub license id
PAPER = "https://arxiv.org/abs/2010.14406"
URL = "https://github.com/huggingface/lerobot"
BIBTEX = """@inproceedings{zeng2020transporter,
  title={Transporter Networks: Rearranging the Visual World for Robotic Manipulation},
  author={Zeng, Andy and Florence, Pete and Tompson, Jonathan and Welker, Stefan and Chien, Jonathan
          and Attarian, Maria and Armstrong, Travis and Krasin, Ivan and Duong, Dan and Sindhwani, Vikas
          and Lee, Johnny},
  booktitle={Conference on Robot Learning (CoRL)},
  year={2020}
}"""
BASE_TAGS = ("lerobot", "ravens", "transporter")


def hub_tags(task: str | None = None, extra: list[str] | tuple[str, ...] = ()) -> list[str]:
    """``lerobot``, ``ravens``, ``transporter``, the task's name, then ``extra`` (no repeats)."""
    out: list[str] = []
    for tag in (*BASE_TAGS, task, *extra):
        if tag and tag not in out:
            out.append(tag)
    return out


def recording_info(root: str | Path | None) -> dict:
    """``{"task", "task_description", "heightmap_source", "commands", "episodes", "successes",
    "mean_total_reward"}`` of a dataset recorded by this project (its manifest), or ``{}`` when
    ``root`` is not one."""
    if not root:
        return {}
    from .datasets.writer import RecordingRefused, read_manifest

    try:
        m = read_manifest(Path(root))
    except RecordingRefused:
        return {}
    if not m:
        return {}
    ident = m.get("identity", {})
    eps = m.get("episodes", [])
    rewards = [float(e.get("ravens/total_reward", 0.0)) for e in eps]
    return {
        "task": ident.get("task"),
        "task_description": ident.get("task_description"),
        "heightmap_source": ident.get("heightmap_source"),
        "seed_split": ident.get("seed_split"),
        "commands": list(m.get("commands", [])),
        "episodes": len(eps),
        "successes": sum(1 for e in eps if e.get("ravens/success")),
        "mean_total_reward": sum(rewards) / len(rewards) if rewards else None,
    }
