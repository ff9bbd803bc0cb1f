"""The figures under docs/ cannot go stale silently: every PNG in docs/tasks (task gallery) and
docs/qmaps (Q-map panels) has a JSON sidecar with the numbers it shows, its captions are what
those numbers make, its sha256 is the image's, and one gallery episode is re-run against its
sidecar (lerobot_transporter/viz/sidecar.py)."""

import json
import re
from pathlib import Path

import pytest

from lerobot_transporter.viz import sidecar

ROOT = Path(__file__).resolve().parents[1]
GALLERY = ROOT / "docs" / "tasks"
QMAPS = ROOT / "docs" / "qmaps"
FIGURES = sorted([*GALLERY.glob("*.png"), *QMAPS.glob("*.png")])


def test_figures_exist():
    assert len(list(GALLERY.glob("*.png"))) >= 12 and len(list(QMAPS.glob("*.png"))) >= 1


@pytest.mark.parametrize("image", FIGURES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_figure_has_a_consistent_sidecar(image):
    """Sidecar present; its image hash is the PNG's (a re-rendered figure needs its new
    sidecar); its captions are what its values make; its maker is recorded."""
    assert sidecar.check_sidecar(image) == []
    rec = sidecar.read_sidecar(image)
    assert rec["kind"] == ("task-gallery" if image.parent == GALLERY else "qmaps")
    made = rec["made_by"]
    assert made["script"] == ("scripts/make_gallery.py" if image.parent == GALLERY else "scripts/export_qmaps.py")
    assert (ROOT / made["script"]).is_file()
    # the code that drew it: a commit, or (figures older than sidecars) the commit that added it
    commit = made["commit"] or made.get("committed_in")
    assert commit and re.fullmatch(r"[0-9a-f]{40}", commit), made


def test_no_sidecar_without_its_figure():
    for folder in (GALLERY, QMAPS):
        for js in folder.glob("*.json"):
            assert js.with_suffix(".png").is_file(), f"{js} describes no image"


def test_gallery_covers_every_task():
    from lerobot_transporter.envs import TASKS

    assert {p.stem for p in GALLERY.glob("*.png")} == set(TASKS)
    for task in TASKS:
        rec = sidecar.read_sidecar(GALLERY / f"{task}.png")
        assert rec["oracle"]["success"], f"{task}: the gallery's oracle episode should solve the task"


def test_gallery_numbers_match_a_rerun():
    """The oracle episode the block-insertion picture shows, re-run now: same steps, reward and
    outcome as its sidecar, so the caption drawn from them is the same."""
    from lerobot_transporter.viz.gallery import oracle_episode

    rec = sidecar.read_sidecar(GALLERY / "block-insertion.png")
    ep = oracle_episode(rec["task"], rec["seed"], rec["heightmap_source"])
    assert ep["steps"] == rec["oracle"]["steps"]
    assert ep["total_reward"] == pytest.approx(rec["oracle"]["total_reward"], abs=1e-6)
    assert ep["success"] == rec["oracle"]["success"]
    assert sidecar.gallery_captions(rec["task"], rec["seed"], ep["steps"], ep["total_reward"]) == rec["captions"]


@pytest.mark.parametrize("image", sorted(QMAPS.glob("*.png")), ids=lambda p: p.name)
def test_qmap_sidecar_records_its_checkpoint(image):
    """No retraining: the sidecar names what made the Q-maps (checkpoint path or random init,
    its training run) and the command that drew the figure; the title shows that checkpoint."""
    rec = sidecar.read_sidecar(image)
    pol = rec["policy"]
    assert pol["random_init"] or pol["path"], pol
    assert pol["config"]["type"] == "transporter" and pol["config"]["n_rotations"] == rec["rows"][0]["n_rotations"]
    for row in rec["captions"]["rows"]:
        assert row["title"].startswith(f"{rec['task']}, seed {rec['seed']}, step ") and pol["label"] in row["title"]
    cmd = rec["made_by"]["command"]
    assert f"--tasks {rec['task']}" in cmd and f"--heightmap-source {rec['heightmap_source']}" in cmd
    assert (f"--policy.path {pol['path']}" in cmd) if pol["path"] else ("--random-init" in cmd)
    if rec["seed"] != 1000:  # the script's default seed
        assert f"--seed {rec['seed']}" in cmd
    if pol["path"]:
        assert pol.get("model_sha256") or pol.get("note"), "a checkpoint's identity: its weights' sha256, or a note"
        assert pol["train"]["steps"] and pol["train"]["episodes"]
    assert len(rec["rows"]) == rec["result"]["steps"]
    assert sum(r["reward"] for r in rec["rows"]) == pytest.approx(rec["result"]["total_reward"], abs=1e-3)


def test_sidecar_catches_a_stale_caption(tmp_path):
    """A sidecar whose numbers no longer make its captions, or whose image changed, is reported."""
    src = GALLERY / "block-insertion.png"
    img = tmp_path / src.name
    img.write_bytes(src.read_bytes())
    rec = json.loads(sidecar.sidecar_path(src).read_text())
    rec["oracle"]["steps"] += 1
    sidecar.sidecar_path(img).write_text(json.dumps(rec))
    assert any("captions" in p for p in sidecar.check_sidecar(img))
    rec["oracle"]["steps"] -= 1
    sidecar.sidecar_path(img).write_text(json.dumps(rec))
    assert sidecar.check_sidecar(img) == []
    img.write_bytes(src.read_bytes() + b"\0")
    assert any("image_sha256" in p for p in sidecar.check_sidecar(img))
