"""JSON sidecars of the figures under docs/: the numbers an image shows, and what made it.

``docs/tasks/<task>.png`` (scripts/make_gallery.py) and ``docs/qmaps/<task>.png``
(scripts/export_qmaps.py) each get ``<task>.json`` beside them. The captions drawn into the
image are made from the sidecar's values by the functions below (the scripts draw exactly
``captions``), and the sidecar stores the image's sha256, so a figure re-rendered without
its sidecar, or a sidecar edited without its figure, fails ``tests/test_docs_figures.py``.
The gallery test also re-runs one task's oracle episode and compares it with the sidecar,
so a change in the simulator or the oracle that moves the numbers shows up as a failing test
instead of a stale picture.

Sidecar fields (both kinds): ``kind`` (``task-gallery`` / ``qmaps``), ``image``,
``image_sha256``, ``task``, ``env_id``, ``seed``, ``heightmap_source``, ``captions``
(every text line of the image that carries a number) and ``made_by`` (``script``,
``command``, ``commit``: the git commit of the code that rendered it, ``dirty``: whether the
tracked files differed from it). The gallery adds ``oracle`` (``steps``, ``total_reward``,
``success``); the Q-map figures add ``policy`` (checkpoint path, ``model_sha256`` of its
weights, the config fields that size the model, its training run) and ``rows`` (the
per-step numbers of each panel title) and ``result``.
"""

from __future__ import annotations

import hashlib
import json
import math
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCHEMA_VERSION = 1


# ---------------------------------------------------------------------------- provenance


def sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def git_state(repo: str | Path = ROOT, ignore: tuple[str, ...] = ("docs/tasks", "docs/qmaps")) -> dict:
    """``{"commit": <HEAD sha or None>, "dirty": bool or None}`` of the code in ``repo``.
    Changes under ``ignore`` (the figures being written) do not count as dirty."""
    def git(*args):
        return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=30)

    try:
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return {"commit": None, "dirty": None}
        status = git("status", "--porcelain", "--untracked-files=no", "--", ".", *(f":!{p}" for p in ignore))
        return {"commit": head.stdout.strip(), "dirty": bool(status.stdout.strip()) if status.returncode == 0 else None}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def made_by(script: str, argv: list[str] | None = None) -> dict:
    """The ``made_by`` record: script, the command line as run, and the code's git state."""
    argv = sys.argv[1:] if argv is None else argv
    return {"script": script, "command": shlex.join([".venv/bin/python", script, *argv]), **git_state()}


# ---------------------------------------------------------------------------- captions


def gallery_captions(task: str, seed: int, steps: int, total_reward: float) -> dict:
    """Every text line of a gallery image (title, left and right panel labels)."""
    return {"title": f"{task} (seed {seed})", "left": "reset",
            "right": f"after oracle: {steps} steps, reward {total_reward:.2f}"}


def qmap_row_title(task: str, seed: int, step: int, label: str, se3: dict | None = None) -> str:
    """Title of one decision step's row; ``se3`` = {"z_mm", "roll_deg", "pitch_deg"}."""
    title = f"{task}, seed {seed}, step {step}: {label}"
    if se3 is not None:
        title += (f"; SE(3) place z {se3['z_mm']:.0f} mm, roll {se3['roll_deg']:.0f}, "
                  f"pitch {se3['pitch_deg']:.0f} deg")
    return title


def qmap_panel_titles(numbers: dict) -> dict:
    """Panel titles of one Q-map row from its numbers (see ``viz.export.panel_numbers``)."""
    return {
        "colour": "colour",
        "height": f"height (0-{numbers['height_max_mm']:.0f} mm)",
        "pick": f"pick Q  (max {numbers['pick_q_max']:.2g})",
        "place": f"place Q, max over {numbers['n_rotations']} rot.",
        "rotation": f"place Q per rotation (bin {numbers['place_bin']}: {numbers['place_yaw_deg']:.0f} deg)",
    }


def qmap_result_title(steps: int, total_reward: float, success: bool) -> str:
    return f"after {steps} step(s): total reward {total_reward:.2f} ({'success' if success else 'not solved'})"


def qmap_result_titles(result: dict) -> dict:
    return {"result": qmap_result_title(result["steps"], result["total_reward"], result["success"]),
            "colour": "colour after", "height": f"height after (0-{result['height_max_mm']:.0f} mm)"}


def qmap_captions(record: dict) -> dict:
    """All captions of a Q-map figure from its sidecar's values."""
    rows = []
    for row in record["rows"]:
        rows.append({"title": qmap_row_title(record["task"], record["seed"], row["step"], record["policy"]["label"],
                                             row.get("se3")),
                     **qmap_panel_titles(row)})
    return {"rows": rows, **qmap_result_titles(record["result"])}


def expected_captions(record: dict) -> dict:
    """The captions a sidecar's values make (what its ``captions`` must equal)."""
    if record["kind"] == "task-gallery":
        o = record["oracle"]
        return gallery_captions(record["task"], record["seed"], o["steps"], o["total_reward"])
    if record["kind"] == "qmaps":
        return qmap_captions(record)
    raise ValueError(f"unknown sidecar kind {record['kind']!r}")


def se3_numbers(action) -> dict:
    """z (mm), roll and pitch (deg) of a 14-number action's place pose (the SE(3) title)."""
    from .. import geometry

    roll, pitch, _yaw = (math.degrees(v) for v in geometry.euler_from_quat(action[10:14]))
    return {"z_mm": 1000.0 * float(action[9]), "roll_deg": float(roll), "pitch_deg": float(pitch)}


# ---------------------------------------------------------------------------- files


def sidecar_path(image: str | Path) -> Path:
    return Path(image).with_suffix(".json")


def write_sidecar(image: str | Path, record: dict) -> Path:
    """Write ``<image>.json`` with ``record`` plus the image's name and sha256."""
    image = Path(image)
    record = {"schema_version": SCHEMA_VERSION, "image": image.name, "image_sha256": sha256(image), **record}
    path = sidecar_path(image)
    path.write_text(json.dumps(record, indent=2, sort_keys=False) + "\n")
    return path


def read_sidecar(image: str | Path) -> dict:
    return json.loads(sidecar_path(image).read_text())


def check_sidecar(image: str | Path) -> list[str]:
    """Problems with an image's sidecar (an empty list when it is consistent with the image)."""
    image = Path(image)
    path = sidecar_path(image)
    if not path.is_file():
        return [f"{image}: no sidecar {path.name}"]
    rec = json.loads(path.read_text())
    problems = []
    for key in ("kind", "image", "image_sha256", "task", "seed", "heightmap_source", "captions", "made_by"):
        if key not in rec:
            problems.append(f"{path}: no {key!r}")
    if problems:
        return problems
    if rec["image"] != image.name:
        problems.append(f"{path}: names image {rec['image']!r}")
    if rec["image_sha256"] != sha256(image):
        problems.append(f"{path}: image_sha256 is not {image.name}'s (re-rendered without its sidecar?)")
    if rec["task"] != image.stem:
        problems.append(f"{path}: task {rec['task']!r} is not the file's name")
    try:
        want = expected_captions(rec)
    except (KeyError, ValueError) as exc:
        return [*problems, f"{path}: cannot make its captions ({exc!r})"]
    if rec["captions"] != want:
        problems.append(f"{path}: captions {rec['captions']} differ from what its values make: {want}")
    return problems
