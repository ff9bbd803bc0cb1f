"""The deterministic demonstrator (``oracle="deterministic"``, ``ravens-record --oracle``): its
pick is fixed relative to the block and its place relative to the fixture, whatever the seed;
it still solves the task; the stochastic default is unchanged."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pybullet")

import gymnasium as gym  # noqa: E402

import lerobot_transporter.envs  # noqa: E402, F401
from lerobot_transporter import geometry as g  # noqa: E402
from lerobot_transporter.schema import decode_action  # noqa: E402

from _helpers import run_oracle  # noqa: E402


def _first_action_in_object_frames(oracle: str, seed: int):
    """(pick offset in the block frame, place offset in the fixture frame) of the first action."""
    env = gym.make("ravens/block-insertion-translation-v1", heightmap_source="orthographic", oracle=oracle)
    try:
        env.reset(seed=seed)
        u = env.unwrapped
        goal = u.ravens_task.goals[0]
        block, fixture_pose = goal.objects[0][0], goal.targets[0]
        pick, place = decode_action(u.oracle_action())
        in_block = g.pose_multiply(g.pose_invert(u.world.get_pose(block)), (pick.position, pick.quaternion))[0]
        in_fixture = g.pose_multiply(g.pose_invert(fixture_pose), (place.position, place.quaternion))[0]
        total, _, _ = run_oracle(env, seed)
    finally:
        env.close()
    return in_block, in_fixture, total


def test_deterministic_picks_and_places_are_fixed_relative_to_block_and_fixture():
    picks, places = [], []
    for seed in (0, 2, 4):
        in_block, in_fixture, total = _first_action_in_object_frames("deterministic", seed)
        assert total > 0.99
        picks.append(in_block[:2])
        places.append(in_fixture[:2])
    # one pixel (3.125 mm) of rounding at most
    assert np.ptp(np.asarray(picks), axis=0).max() < 0.0035 and np.abs(np.asarray(picks)).max() < 0.0035
    assert np.ptp(np.asarray(places), axis=0).max() < 0.0035


def test_the_stochastic_oracle_still_varies_its_pick():
    picks = [_first_action_in_object_frames("stochastic", seed)[0][:2] for seed in (0, 2, 4)]
    assert np.ptp(np.asarray(picks), axis=0).max() > 0.005


def test_a_bad_oracle_name_is_refused():
    with pytest.raises(ValueError, match=r"oracle: expected one of \('stochastic', 'deterministic'\)"):
        gym.make("ravens/block-insertion-translation-v1", oracle="expert")


def test_ravens_record_stores_the_deterministic_oracle_in_the_manifest(tmp_path):
    import json

    from lerobot_transporter.scripts.record import main

    root = tmp_path / "det"
    assert main(["--task", "block-insertion-translation", "--episodes", "1", "--root", str(root), "--oracle",
                 "deterministic", "--heightmap-source", "orthographic", "--in-process", "--no-progress"]) == 0
    manifest = json.loads((root / "meta" / "ravens_recording.json").read_text())
    assert '"oracle": "deterministic"' in json.dumps(manifest)
