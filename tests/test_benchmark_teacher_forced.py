"""benchmarks/teacher_forced.py bookkeeping: per-step counts and medians, and the report's rows
(the rollout itself needs a trained checkpoint; its loop is the oracle's, tested elsewhere)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from _helpers import load_benchmark


@pytest.fixture(scope="module")
def tf():
    return load_benchmark("teacher_forced")


def _step(on, ok, pick_mm, place_mm):
    return {"pick_on_object": on, "place_ok": ok, "pick_mm": pick_mm, "place_mm": place_mm}


def test_counts_and_medians_per_step_and_overall(tf):
    episodes = [{"seed": 1, "steps": [_step(True, True, 5.0, 3.0), _step(False, False, 80.0, 90.0)]},
                {"seed": 3, "steps": [_step(True, False, 7.0, 30.0)]}]
    s = tf.summarize(episodes)
    assert s["episodes"] == 2
    assert s["by_step"][0] == {"n": 2, "pick_on_object": 2, "place_ok": 1, "pick_mm": 6.0, "place_mm": 16.5}
    assert s["by_step"][1] == {"n": 1, "pick_on_object": 0, "place_ok": 0, "pick_mm": 80.0, "place_mm": 90.0}
    assert s["all"]["n"] == 3 and s["all"]["place_ok"] == 1 and s["all"]["pick_mm"] == 7.0
    args = SimpleNamespace(task="towers-of-hanoi", command="python benchmarks/teacher_forced.py ...", checkpoint="ck",
                           split="train", seed=1000, heightmap_source="orthographic", place_radius_mm=10.0)
    text = tf.markdown(s, args, "Test CPU")
    assert "| 1 | 2 | 2 | 1 | 6.0 / 16.5 |" in text and "| all | 3 | 2 | 1 | 7.0 / 30.0 |" in text
    assert "the demos' own train seeds" in text and "Test CPU" in text


def test_bad_arguments_are_named(tf, tmp_path):
    with pytest.raises(SystemExit):
        tf.main(["--checkpoint", str(tmp_path), "--task", "towers-of-hanoi"])  # no config.json
    with pytest.raises(SystemExit):
        tf.main(["--checkpoint", str(tmp_path), "--task", "towers-of-hanoi", "--episodes", "0"])
