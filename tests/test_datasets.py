"""Oracle demonstrations as LeRobot v3 datasets (issue 4). Fast: orthographic maps, few episodes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from lerobot_transporter.datasets import features as F

PY = sys.executable
ENV = {**os.environ, "HF_HUB_OFFLINE": "1"}
ORTHO = dict(heightmap_source="orthographic", progress=False, commit_every=1)

# Plain LeRobot, no project code: dump every feature of every frame to an npz.
DUMP = textwrap.dedent(
    """
    import sys, json, numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    assert not any(m.startswith("lerobot_transporter") for m in sys.modules)
    ds = LeRobotDataset(sys.argv[1], root=sys.argv[2])
    hf = ds.hf_dataset.with_format(None)
    out = {}
    for i in range(len(ds)):
        item = ds[i]
        for k, v in item.items():
            if hasattr(v, "numpy"):
                out[f"{i}|{k}"] = v.numpy()
    eps = ds.meta.episodes
    out["seeds"] = np.array(eps["ravens/seed"])
    out["lengths"] = np.array(eps["length"])
    assert not any(m.startswith("lerobot_transporter") for m in sys.modules)
    np.savez(sys.argv[3], **out)
    print(json.dumps({"frames": len(ds), "episodes": ds.num_episodes, "task": item["task"]}))
    """
)


def plain_dump(root: Path, repo_id: str, tmp: Path) -> tuple[dict, dict]:
    out = tmp / f"dump_{root.name}.npz"
    p = subprocess.run([PY, "-c", DUMP, repo_id, str(root), str(out)], capture_output=True, text=True, env=ENV, cwd="/")
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1]), dict(np.load(out))


def env_frames(task: str, seeds: list[int]) -> list[dict]:
    import gymnasium as gym

    from lerobot_transporter.datasets.recorder import simulate_episode
    from lerobot_transporter.envs import gym_id

    env = gym.make(gym_id(task), heightmap_source="orthographic")
    frames = []
    for s in seeds:
        frames += simulate_episode(env, s, False).frames
    env.close()
    return frames


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    from lerobot_transporter.datasets.recorder import record

    base = tmp_path_factory.mktemp("rec")
    out = {}
    for task, n in (("block-insertion", 2), ("block-insertion-translation", 1)):
        root = base / task
        res = record(task, n, root, f"local/{task}", **ORTHO,
                     command=f"ravens-record --task {task} --episodes {n} --root {root} --heightmap-source orthographic")
        out[task] = (root, res)
    return out


def test_features_module_is_pure():
    code = "import sys, lerobot_transporter.datasets.features as f; f.build_features(2, True); " \
           "assert 'pybullet' not in sys.modules and 'torch' not in sys.modules and 'lerobot' not in sys.modules"
    subprocess.run([PY, "-c", code], check=True, env=ENV)


def test_feature_names_follow_schema_and_traps():
    from lerobot_transporter import schema

    feats = F.build_features(3, include_cameras=True)
    assert feats[schema.FEATURE_COLOR]["shape"] == (320, 160, 3)
    assert feats[schema.FEATURE_HEIGHTMAP]["dtype"] == "float32" and tuple(feats[schema.FEATURE_HEIGHTMAP]["shape"]) == (320, 160)
    assert feats[schema.FEATURE_ACTION]["names"] == schema.ACTION_NAMES
    assert feats[F.FEATURE_GT_POSES]["shape"] == (21,)
    for k, ft in feats.items():
        assert "/" not in k and (ft["dtype"] == "image" or "image" not in k)
        # no 2-D float features (stats trap) except the height map, whose stats stay
        # consistent because every episode has >= 2 frames (tested below)
        assert ft["dtype"] == "image" or len(ft["shape"]) == 1 or k == schema.FEATURE_HEIGHTMAP


def test_record_two_tasks_bit_exact(recorded, tmp_path):
    for task, (root, res) in recorded.items():
        assert res.episodes == res.added and res.failures_skipped == 0
        meta, dump = plain_dump(root, f"local/{task}", tmp_path)
        seeds = [int(s) for s in dump["seeds"]]
        assert seeds == [1_000_000 + 2 * i for i in range(len(seeds))]
        expected = env_frames(task, seeds)
        assert meta["frames"] == len(expected) == int(dump["lengths"].sum())
        for i, fr in enumerate(expected):
            got_c = dump[f"{i}|observation.images.color"]  # float CHW in [0, 1]
            np.testing.assert_array_equal(np.round(got_c * 255).astype(np.uint8).transpose(1, 2, 0), fr["observation.images.color"])
            hm = dump[f"{i}|observation.heightmap"]
            assert hm.dtype == np.float32 and hm.shape == (320, 160)
            np.testing.assert_array_equal(hm, fr["observation.heightmap"])  # mm, bit-exact
            for key in ("action", F.FEATURE_GT_POSES, F.FEATURE_GT_SIZES, F.FEATURE_GT_MASK, F.FEATURE_GT_IDS,
                        F.FEATURE_REWARD, F.FEATURE_DONE, F.FEATURE_SUCCESS, "observation.state"):
                np.testing.assert_array_equal(dump[f"{i}|{key}"].reshape(-1), np.asarray(fr[key]).reshape(-1).astype(dump[f"{i}|{key}"].dtype), err_msg=key)
        # frame layout: the last frame of each episode is the final observation
        done = [bool(dump[f"{i}|next.done"]) for i in range(meta["frames"])]
        assert sum(done) == len(seeds) and done[-1]


def test_dataloader_and_episode_metadata(recorded):
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, _ = recorded["block-insertion"]
    ds = LeRobotDataset("local/block-insertion", root=root)
    batches = list(torch.utils.data.DataLoader(ds, batch_size=2, num_workers=0))
    assert sum(b["action"].shape[0] for b in batches) == len(ds)
    assert batches[0]["observation.heightmap"].shape[1:] == (320, 160)
    ep = ds.meta.episodes[0]
    assert ep["ravens/source"] == "oracle" and ep["ravens/split"] == "train" and ep["ravens/success"]
    assert ep["ravens/total_reward"] > 0.99


def test_resume_continues_without_duplicates(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_transporter.datasets.recorder import record

    root = tmp_path / "bi"
    record("block-insertion", 1, root, "local/bi", **ORTHO)
    again = record("block-insertion", 1, root, "local/bi", **ORTHO)
    assert again.added == 0 and again.tried == 0
    more = record("block-insertion", 3, root, "local/bi", **ORTHO)
    assert more.added == 2 and more.episodes == 3
    seeds = LeRobotDataset("local/bi", root=root).meta.episodes["ravens/seed"]
    assert list(seeds) == [1_000_000, 1_000_002, 1_000_004]


@pytest.mark.parametrize("how", [dict(workers=2), dict(workers=1, pipeline=False), dict(workers=1, pipeline=True)],
                         ids=["two-workers", "in-process", "pipelined"])
def test_same_dataset_whatever_the_workers(recorded, tmp_path, how):
    """K worker processes, or one worker process overlapping the writing, or simulation in
    the recording process: the same seeds give the same dataset."""
    from lerobot_transporter.datasets.recorder import record

    root1, _ = recorded["block-insertion"]
    root2 = tmp_path / "other"
    record("block-insertion", 2, root2, "local/block-insertion", **how, **ORTHO)
    _, a = plain_dump(root1, "local/block-insertion", tmp_path)
    _, b = plain_dump(root2, "local/block-insertion", tmp_path)
    assert sorted(a) == sorted(b)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def _cli(*args, **kw):
    return subprocess.run([PY, "-m", "lerobot_transporter.scripts.record", *args], capture_output=True,
                          text=True, env=ENV, **kw)


def test_refusals(recorded, tmp_path):
    root, _ = recorded["block-insertion"]
    p = _cli("--task", "block-insertion-translation", "--episodes", "1", "--root", str(root), "--heightmap-source", "orthographic")
    assert p.returncode == 2 and "different settings" in p.stderr and "--overwrite" in p.stderr
    p = _cli("--task", "block-insertion", "--episodes", "1", "--root", str(root), "--include-cameras", "--heightmap-source", "orthographic")
    assert p.returncode == 2 and "include_cameras" in p.stderr
    p = _cli("--task", "no-such-task", "--episodes", "1", "--root", str(tmp_path / "x"))
    assert p.returncode == 2 and "unknown task" in p.stderr and "block-insertion" in p.stderr
    p = _cli("--task", "block-insertion", "--episodes", "0", "--root", str(tmp_path / "x"))
    assert p.returncode == 2 and "--episodes must be >= 1" in p.stderr
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if not os.access(ro, os.W_OK):  # (root ignores permissions)
            p = _cli("--task", "block-insertion", "--episodes", "1", "--root", str(ro / "ds"))
            assert p.returncode == 2 and "not writable" in p.stderr
    finally:
        ro.chmod(0o700)
    other = tmp_path / "notes"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    p = _cli("--task", "block-insertion", "--episodes", "1", "--root", str(other), "--overwrite")
    assert p.returncode == 2 and "not a LeRobot dataset" in p.stderr and (other / "keep.txt").exists()


def test_kill_9_leaves_committed_episodes_readable_then_resume(tmp_path):
    root = tmp_path / "killed"
    args = ["--task", "block-insertion", "--episodes", "4", "--root", str(root), "--heightmap-source",
            "orthographic", "--commit-every", "1", "--no-progress"]
    proc = subprocess.Popen([PY, "-m", "lerobot_transporter.scripts.record", *args], env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    manifest = root / "meta/ravens_recording.json"
    deadline = time.time() + 240
    n = 0
    while time.time() < deadline and proc.poll() is None:
        try:
            n = json.loads(manifest.read_text())["committed"]["total_episodes"]
        except (OSError, ValueError, KeyError):
            n = 0
        if n >= 1:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    n = json.loads(manifest.read_text())["committed"]["total_episodes"]
    meta, dump = plain_dump(root, "local/ravens_block_insertion", tmp_path)  # no repair ran
    assert meta["episodes"] >= n >= 1
    p = _cli(*args)
    assert p.returncode == 0, p.stderr[-2000:]
    meta, dump = plain_dump(root, "local/ravens_block_insertion", tmp_path)
    assert meta["episodes"] == 4
    assert list(dump["seeds"]) == [1_000_000 + 2 * i for i in range(4)]


def test_cli_card_and_push_stub(recorded, tmp_path, monkeypatch):
    """The Hub is not reachable here: HfApi and the card upload are replaced by recording stubs."""
    from huggingface_hub import DatasetCard

    from lerobot_transporter.datasets import card, push

    root, _ = recorded["block-insertion-translation"]
    path = card.write_card(root, "user/ravens_bit")
    text = path.read_text()
    assert "block-insertion-translation" in text and "observation.heightmap" in text and "millimetres" in text
    # Hub-ready: task, the commands that made it, results, license and tags
    meta = text.split("---")[1]
    for tag in ("lerobot", "ravens", "transporter", "block-insertion-translation"):
        assert f"- {tag}\n" in meta, (tag, meta)
    assert "license: apache-2.0" in meta and "Apache-2.0" in text
    assert "- task: `block-insertion-translation`" in text and "oracle successes (total reward > 0.99): 1 of 1" in text
    assert "mean total reward 1.000" in text
    assert f"ravens-record --task block-insertion-translation --episodes 1 --root {root}" in text  # Made with
    calls = []

    class FakeApi:
        def __init__(self, *a, **k):
            pass

        def __getattr__(self, name):
            return lambda *a, **k: calls.append((name, k))

    import lerobot.datasets.lerobot_dataset as lds

    monkeypatch.setattr(lds, "HfApi", FakeApi)
    monkeypatch.setattr(DatasetCard, "push_to_hub", lambda self, **k: calls.append(("card.push_to_hub", {"text": str(self), **k})))
    push.push_dataset(root, "user/ravens_bit", private=True)
    names = [c[0] for c in calls]
    assert names[:2] == ["create_repo", "upload_folder"] and "create_tag" in names
    create = dict(calls[0][1])
    assert create["repo_id"] == "user/ravens_bit" and create["private"] is True and create["repo_type"] == "dataset"
    upload = dict(calls[1][1])
    assert Path(upload["folder_path"]) == root and "images/" in upload["ignore_patterns"]
    card_call = dict(next(c for c in calls if c[0] == "card.push_to_hub")[1])
    assert "block-insertion-translation" in card_call["text"]
    with pytest.raises(Exception, match="Hub id"):
        push.push_dataset(root, "local/x")


def test_episodes_of_different_lengths_keep_stats_consistent(tmp_path):
    """2-frame and 4-frame episodes in one dataset: the 2-D height map's stats aggregate."""
    from lerobot_transporter.datasets.writer import DemoWriter, EpisodeMeta

    feats = F.build_features(max_objects=2)
    rng = np.random.default_rng(0)

    def frame(done):
        info = {"object_poses": np.zeros((2, 7)), "object_sizes": np.zeros((2, 3)),
                "object_mask": np.zeros(2, bool), "object_ids": -np.ones(2, int), "is_success": done}
        obs = {"pixels": {"color": rng.integers(0, 255, (320, 160, 3), dtype=np.uint8)},
               "heightmap": (rng.random((320, 160)) * 40).astype(np.float32),
               "agent_pos": np.array([0.5, 0, 0.3, 0, 0, 0, 1], np.float32)}
        return obs, info

    w = DemoWriter.open(tmp_path / "ds", "local/mixed", feats, identity={"task": "synthetic"})
    for seed, steps in ((0, 1), (2, 3), (4, 1)):
        obs_infos = [frame(t == steps) for t in range(steps + 1)]
        frames = F.episode_frames([o for o, _ in obs_infos], [np.r_[0.5, 0, 0, 0, 0, 0, 1, 0.5, 0, 0, 0, 0, 0, 1].astype(np.float32)] * steps,
                                  [0.0] * steps, [i for _, i in obs_infos], "synthetic", max_objects=2)
        w.add_episode(frames, EpisodeMeta(seed=seed, split="train", total_reward=1.0, success=True))
        w.commit()
    w.close()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/mixed", root=tmp_path / "ds")
    assert ds.meta.total_episodes == 3 and ds.meta.total_frames == 2 + 4 + 2
    assert ds[3]["observation.heightmap"].shape == (320, 160)


def _synthetic_episode(rng, steps: int, max_objects: int = 2) -> list[dict]:
    def frame(done):
        info = {"object_poses": np.zeros((max_objects, 7)), "object_sizes": np.zeros((max_objects, 3)),
                "object_mask": np.zeros(max_objects, bool), "object_ids": -np.ones(max_objects, int),
                "is_success": done}
        obs = {"pixels": {"color": rng.integers(0, 255, (320, 160, 3), dtype=np.uint8)},
               "heightmap": (rng.random((320, 160)) * 40).astype(np.float32),
               "agent_pos": np.array([0.5, 0, 0.3, 0, 0, 0, 1], np.float32)}
        return obs, info

    obs_infos = [frame(t == steps) for t in range(steps + 1)]
    act = np.r_[0.5, 0, 0, 0, 0, 0, 1, 0.5, 0, 0, 0, 0, 0, 1].astype(np.float32)
    return F.episode_frames([o for o, _ in obs_infos], [act] * steps, [0.0] * steps, [i for _, i in obs_infos],
                            "synthetic", max_objects=max_objects)


def test_interrupted_or_refused_episode_write_keeps_the_others(tmp_path, monkeypatch):
    """Episodes are written into the scratch session as they are added. Ctrl-C inside
    LeRobot's save_episode keeps that (finished) episode pending and the commit rebuilds the
    session from the kept frames; a frame LeRobot refuses drops only its own episode. Every
    other episode is committed bit-exactly, in order."""
    import lerobot.datasets.lerobot_dataset as lds
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_transporter.datasets.writer import DemoWriter, EpisodeMeta

    feats = F.build_features(max_objects=2)
    rng = np.random.default_rng(3)
    episodes = [_synthetic_episode(rng, steps) for steps in (1, 2, 1, 1)]
    w = DemoWriter.open(tmp_path / "ds", "local/interrupted", feats, identity={"task": "synthetic"})
    meta = [EpisodeMeta(seed=s, split="train", total_reward=1.0, success=True) for s in range(5)]
    w.add_episode(episodes[0], meta[0])
    real_save = lds.LeRobotDataset.save_episode
    calls = {"n": 0}

    def interrupted_save(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 1:
            raise KeyboardInterrupt
        return real_save(self, *a, **k)

    monkeypatch.setattr(lds.LeRobotDataset, "save_episode", interrupted_save)
    with pytest.raises(KeyboardInterrupt):
        w.add_episode(episodes[1], meta[1])
    assert w.num_pending == 2
    w.add_episode(episodes[2], meta[2])
    bad = [dict(f) for f in episodes[3]]
    bad[0]["observation.heightmap"] = np.zeros((10, 10), np.float32)
    with pytest.raises(ValueError):
        w.add_episode(bad, meta[4])
    assert w.num_pending == 3
    assert w.commit() == 3
    w.add_episode(episodes[3], meta[3])  # a new session after the commit
    assert w.commit() == 1
    w.close()
    ds = LeRobotDataset("local/interrupted", root=tmp_path / "ds")
    assert ds.meta.total_episodes == 4 and list(ds.meta.episodes["ravens/seed"]) == [0, 1, 2, 3]
    want = [f for ep in episodes for f in ep]
    assert len(ds) == len(want)
    for i, f in enumerate(want):
        got = ds[i]
        assert np.array_equal(got["observation.heightmap"].numpy(), f["observation.heightmap"])
        color = (got["observation.images.color"].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8)
        assert np.array_equal(color, f["observation.images.color"])
