"""benchmarks/sim_speed.py's "original" column: read from the side-by-side results file, the
table says where it came from, and a task the file lacks (or no file at all) gives "-" rather than
a crash (no simulation here: the rows are made by hand)."""

from __future__ import annotations

import json

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def ss():
    return load_benchmark("sim_speed")


def _row(s_per_episode: float) -> dict:
    return {"s_per_episode": s_per_episode, "s_per_reset": 0.1, "s_per_step": 0.2, "success": 1.0, "steps": 1.0,
            "s_episodes": [s_per_episode] * 3}  # fmt: skip


@pytest.fixture
def original_file(tmp_path):
    data = {
        "source": "google-research/ravens",
        "commit": "4752ffab487ebd387781ad7890aa540ae2780970",
        "cpu": "Test CPU 9000",
        "date": "2026-01-02",
        "pybullet": "3.2.7",
        "tasks": {"block-insertion": {"s_per_episode": 3.0, "episodes": 3, "seeds": [0, 2, 4]}},
    }
    path = tmp_path / "sim_speed_original.json"
    path.write_text(json.dumps(data))
    return path


def test_row_uses_the_files_seconds(ss, original_file):
    original = ss.load_original(original_file)
    row = ss.table_row("block-insertion", "cameras", _row(0.5), original)
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[0] == "block-insertion" and cells[3] == "3"
    assert cells[-2] == "3.00" and cells[-1] == "6.0x"


def test_missing_task_gives_dash(ss, original_file):
    row = ss.table_row("sweeping-piles", "orthographic", _row(0.5), ss.load_original(original_file))
    assert row.rstrip().endswith("| - | - |")


def test_missing_file_gives_dash_and_says_so(ss, tmp_path):
    missing = tmp_path / "nope.json"
    original = ss.load_original(missing)
    assert original == {}
    assert ss.table_row("block-insertion", "cameras", _row(0.5), original).rstrip().endswith("| - | - |")
    assert "no measurement file" in ss.original_note(original, missing)


def test_header_says_where_the_figures_came_from(ss, original_file):
    lines = ss.header_lines("python benchmarks/sim_speed.py --episodes 3", 3, ss.load_original(original_file), original_file)
    note = next(line for line in lines if line.startswith("Original s/episode"))
    assert "Test CPU 9000" in note and "2026-01-02" in note and "4752ffab487e" in note
    assert str(original_file) in note or original_file.name in note
    assert lines[-2].startswith("| task |") and "original s/episode" in lines[-2]


def test_committed_results_file_covers_the_readme_tasks(ss):
    original = ss.load_original(ss.DEFAULT_ORIGINAL)
    assert original, "benchmarks/results/sim_speed_original.json is missing"
    for key in ("source", "commit", "cpu", "date", "pybullet", "tasks"):
        assert key in original
    for task, entry in original["tasks"].items():
        assert entry["s_per_episode"] > 0, task
        assert len(entry["seeds"]) == entry["episodes"] == len(entry["s_episodes"]), task
