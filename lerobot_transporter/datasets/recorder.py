"""Record oracle demonstrations of a Ravens task into a LeRobot v3 dataset.

Seeds (documented, disjoint, and away from ``lerobot-eval``'s default ``1000, 1001, ...``):

=========  ==========================  ====================  ==================
split      seed of episode index i     range                 env object split
=========  ==========================  ====================  ==================
train      1_000_000 + 2 i (even)      [1_000_000, 1_800_000)   ``mode="train"``
val        2_000_001 + 2 i (odd)       [2_000_001, 2_800_001)   ``mode="val"``
test       3_000_001 + 2 i (odd)       [3_000_001, 3_800_001)   ``mode="test"``
=========  ==========================  ====================  ==================

(Parity follows Ravens: train even, val/test odd.) ``first_seed`` overrides the start (step
stays 2), e.g. to record the eval seeds on purpose.

Seeds are tried in order; like Ravens, only episodes the oracle completed (total reward
> 0.99) are kept unless ``keep_failures``; a failed seed is skipped, never retried. A run of N
episodes is therefore "the first N kept seeds of the split", whatever the number of worker
processes: workers simulate, the main process writes in seed order.

Pipelining: on a machine with more than one CPU even ``workers=1`` simulates in a worker
process, so the main process writes (LeRobot's ``save_episode`` and the commits) while the next
episodes are simulated; recording then runs at the speed of the simulation. ``pipeline=False``
(``--in-process``) simulates in the calling process instead.

Shards (``shard=(i, n)``, for several machines): the split's seed indices are cut into n equal
contiguous blocks; shard i records ``N // n`` (+1 for the first ``N % n`` shards) kept episodes
from the start of block i. Merging shards 0..n-1 in order (``merge_shards``) gives a dataset in
seed order.
"""

from __future__ import annotations

import logging
import math
import multiprocessing as mp
import os
import signal
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .features import build_features, episode_frames
from .writer import COMPAT_KEYS, DemoWriter, EpisodeMeta, RecordingRefused

logger = logging.getLogger(__name__)

SPLIT_FIRST_SEED = {"train": 1_000_000, "val": 2_000_001, "test": 3_000_001}
SEED_STEP = 2
#: Seed indices per split (the split's seeds are first + 2 * index, index < this).
SPLIT_INDEX_SPAN = 400_000
HEIGHTMAP_SOURCES = ("cameras", "orthographic")
#: A commit (LeRobot's finalize, publishing, the next session's resume) may take at most this
#: fraction of the recording time (auto commit policy). Episodes are written as they arrive
#: (``DemoWriter.add_episode``), so a rare commit leaves little for the last one.
COMMIT_OVERHEAD = 0.05
#: ...but commit at least this often (seconds), and when pending frames exceed this many bytes.
MAX_COMMIT_INTERVAL_S = 60.0
MAX_PENDING_BYTES = 512 * 2**20
#: Episodes handed out ahead per worker process (so workers keep simulating during a commit);
#: 2 with the raw cameras (about 20 MB per frame in flight). Without the cameras it grows to
#: cover the last commit's duration (1.5x, in episodes of the mean simulation time), up to the max.
LOOKAHEAD_PER_WORKER = 4
MAX_LOOKAHEAD_PER_WORKER = 32


def seed_for(split: str, index: int, first_seed: int | None = None) -> int:
    start = SPLIT_FIRST_SEED[split] if first_seed is None else int(first_seed)
    return start + SEED_STEP * int(index)


def shard_plan(episodes: int, shard: tuple[int, int]) -> tuple[int, int, int]:
    """(episodes for this shard, first seed index, one-past-last seed index) of shard i/n."""
    i, n = shard
    block = SPLIT_INDEX_SPAN // n
    count = episodes // n + (1 if i < episodes % n else 0)
    return count, i * block, (i + 1) * block


@dataclass
class EpisodeResult:
    seed: int
    frames: list
    total_reward: float
    success: bool
    steps: int
    sim_s: float


# ------------------------------------------------------------------------------ simulation
_ENV = None
_ENV_CFG: dict = {}


def _init_worker(cfg: dict) -> None:
    global _ENV, _ENV_CFG
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    _ENV_CFG = cfg
    _ENV = None


def _make_env(cfg: dict):
    import gymnasium as gym

    from lerobot_transporter.envs import gym_id

    return gym.make(
        gym_id(cfg["task"]),
        include_state=cfg.get("include_state", False),
        heightmap_source=cfg["heightmap_source"],
        include_cameras=cfg["include_cameras"],
        mode=cfg["mode"],
    )


def simulate_episode(env, seed: int, include_cameras: bool) -> EpisodeResult:
    """Run the oracle from ``reset(seed)`` to the end; frames follow ``features.episode_frames``."""
    t0 = time.perf_counter()
    u = env.unwrapped
    obs, info = env.reset(seed=int(seed))
    observations, infos, actions, rewards = [obs], [info], [], []
    done = False
    while not done:
        action = u.oracle_action()
        if action is None:
            break
        obs, reward, terminated, truncated, info = env.step(action)
        actions.append(np.asarray(action, np.float32))
        rewards.append(float(reward))
        observations.append(obs)
        infos.append(info)
        done = bool(terminated or truncated)
    total = float(infos[-1]["total_reward"])
    frames = episode_frames(
        observations, actions, rewards, infos, u.task_description, u.ravens_task.max_objects, include_cameras
    )
    return EpisodeResult(int(seed), frames, total, bool(total > 0.99), len(actions), time.perf_counter() - t0)


def _worker_run(seed: int) -> EpisodeResult:
    global _ENV
    if _ENV is None:
        _ENV = _make_env(_ENV_CFG)
    return simulate_episode(_ENV, seed, _ENV_CFG["include_cameras"])


# ------------------------------------------------------------------------------ recording
@dataclass
class RecordResult:
    root: Path
    episodes: int  # committed episodes in the dataset
    added: int  # committed by this run
    tried: int  # seeds simulated by this run
    failures_skipped: int
    elapsed_s: float
    sim_s: float
    commit_s: float
    repaired: list = field(default_factory=list)
    interrupted: bool = False


def task_info(task: str) -> tuple[str, int]:
    """(language description, max_objects) of a task, without building a simulator."""
    from lerobot_transporter.envs import get_task_class

    cls = get_task_class(task)
    obj = cls(mode="train")
    return obj.description, int(cls.max_objects)


def record(
    task: str,
    episodes: int,
    root: str | Path,
    repo_id: str,
    *,
    workers: int = 1,
    shard: tuple[int, int] = (0, 1),
    seed_split: str = "train",
    first_seed: int | None = None,
    keep_failures: bool = False,
    include_cameras: bool = False,
    heightmap_source: str = "cameras",
    overwrite: bool = False,
    commit_every: int = 0,
    command: str | None = None,
    progress: bool = True,
    on_commit: Callable[[DemoWriter], None] | None = None,
    max_failures: int | None = None,
    pipeline: bool | None = None,
    include_state: bool = False,
) -> RecordResult:
    """Record (or continue recording) ``episodes`` kept oracle episodes into ``root``.

    ``commit_every``: 0 = automatic (commits take at most ``COMMIT_OVERHEAD`` of the time, at
    least every ``MAX_COMMIT_INTERVAL_S``; the first episode is committed at once); k >= 1 =
    commit after every k kept episodes. A kill -9 loses only uncommitted episodes, which the
    next run records again.

    ``pipeline``: simulate in worker processes even when ``workers=1`` (writing overlaps the
    simulation); None = when the machine has more than one CPU. The dataset is the same either
    way.

    ``include_state``: also record ``observation.environment_state`` (the env's ground-truth
    state, the GT-State baselines' input).
    """
    if episodes < 1:
        raise RecordingRefused(f"--episodes must be >= 1, got {episodes}")
    if workers < 1:
        raise RecordingRefused(f"--workers must be >= 1, got {workers}")
    if seed_split not in SPLIT_FIRST_SEED:
        raise RecordingRefused(f"--seed-split must be one of {sorted(SPLIT_FIRST_SEED)}, got {seed_split!r}")
    if heightmap_source not in HEIGHTMAP_SOURCES:
        raise RecordingRefused(f"--heightmap-source must be one of {HEIGHTMAP_SOURCES}, got {heightmap_source!r}")
    i_shard, n_shards = shard
    if not (n_shards >= 1 and 0 <= i_shard < n_shards):
        raise RecordingRefused(f"--shard must be i/n with 0 <= i < n, got {i_shard}/{n_shards}")
    try:
        description, max_objects = task_info(task)
    except ValueError as exc:
        raise RecordingRefused(str(exc)) from exc

    target, first_index, end_index = shard_plan(episodes, shard)
    features = build_features(max_objects, include_cameras, include_state)
    identity = {
        "task": task,
        "task_description": description,
        "heightmap_source": heightmap_source,
        "include_cameras": bool(include_cameras),
        "seed_split": seed_split,
        "first_seed": seed_for(seed_split, 0, first_seed),
        "seed_step": SEED_STEP,
        "shard": f"{i_shard}/{n_shards}",
        "keep_failures": bool(keep_failures),
        "source": "oracle",
        **({"include_state": True} if include_state else {}),
    }
    # Appends to any dataset of the same task and frame settings (e.g. one the teleop recorder
    # created); this recorder's own settings (seeds, shard) must match when it resumes.
    writer = DemoWriter.open(root, repo_id, features, identity, overwrite=overwrite, command=command,
                             compat_keys=COMPAT_KEYS)
    t_start = time.perf_counter()
    next_index = int(writer.progress.get("next_seed_index", first_index))
    result = RecordResult(Path(writer.root), writer.num_episodes, 0, 0, 0, 0.0, 0.0, 0.0, writer.repaired)
    if target == 0:
        return result
    # Only the oracle's own episodes count towards --episodes (teleop ones may share the root).
    remaining = target - writer.num_episodes_from("oracle")
    if remaining <= 0:
        logger.info("%s already holds %d oracle episodes (>= %d): nothing to do", writer.root, target - remaining, target)
        result.elapsed_s = time.perf_counter() - t_start
        return result
    if max_failures is None:
        max_failures = 20 * target + 50

    cfg = {
        "task": task,
        "include_state": bool(include_state),
        "heightmap_source": heightmap_source,
        "include_cameras": bool(include_cameras),
        "mode": seed_split,
    }
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=target, initial=target - remaining, desc=f"{task} [{seed_split}]", unit="ep", dynamic_ncols=True)

    pool = None
    env = None
    if pipeline is None:
        pipeline = (os.cpu_count() or 1) > 1
    if workers > 1 or pipeline:
        ctx = mp.get_context("spawn")
        pool = ctx.Pool(workers, initializer=_init_worker, initargs=(cfg,))
    else:
        env = _make_env(cfg)

    def seeds():
        idx = next_index
        while idx < end_index:
            yield idx
            idx += 1

    seed_iter = seeds()
    window: deque = deque()

    def submit() -> bool:
        idx = next(seed_iter, None)
        if idx is None:
            return False
        seed = seed_for(seed_split, idx, first_seed)
        if pool is not None:
            window.append((idx, pool.apply_async(_worker_run, (seed,))))
        else:
            window.append((idx, seed))
        return True

    def lookahead() -> int:
        """Episodes to keep handed out: enough that the workers do not run dry while the main
        process commits (a commit's length grows with the dataset; the workers then idle)."""
        if pool is None:
            return 1
        if include_cameras:
            return 2 * workers
        per = LOOKAHEAD_PER_WORKER
        if result.tried and result.sim_s > 0 and writer.last_commit_s > 0:
            # a worker simulates 1.5 x the last commit's duration in this many episodes
            per = max(per, math.ceil(1.5 * writer.last_commit_s / (result.sim_s / result.tried)) + 1)
        return min(per, MAX_LOOKAHEAD_PER_WORKER) * workers

    def refill() -> None:
        while len(window) < lookahead() and submit():
            pass

    last_commit = time.perf_counter()
    committed_once = False
    kept_pending = 0
    failures_in_a_row = 0
    pending_index = next_index

    def do_commit() -> None:
        nonlocal last_commit, committed_once, kept_pending
        t0 = time.perf_counter()
        writer.commit(progress={**writer.progress, "next_seed_index": pending_index})
        result.commit_s += time.perf_counter() - t0
        last_commit = time.perf_counter()
        committed_once = True
        kept_pending = 0
        if on_commit is not None:
            on_commit(writer)

    try:
        refill()
        while window and writer.num_episodes_from("oracle") + writer.num_pending < target:
            idx, handle = window.popleft()
            res = handle.get() if pool is not None else simulate_episode(env, handle, include_cameras)
            refill()
            result.tried += 1
            result.sim_s += res.sim_s
            pending_index = idx + 1
            if (res.success or keep_failures) and res.steps >= 1:
                writer.add_episode(
                    res.frames,
                    EpisodeMeta(seed=res.seed, split=seed_split, total_reward=res.total_reward, success=res.success),
                )
                kept_pending += 1
                failures_in_a_row = 0
                if bar is not None:
                    bar.update(1)
            else:
                result.failures_skipped += 1
                failures_in_a_row += 1
                if bar is not None:
                    bar.set_postfix_str(f"skipped {result.failures_skipped} failed seeds")
                if failures_in_a_row > max_failures:
                    raise RuntimeError(
                        f"{task}: the oracle failed on {failures_in_a_row} seeds in a row; giving up"
                    )
            since = time.perf_counter() - last_commit
            if commit_every > 0:
                due = kept_pending >= commit_every
            else:
                due = kept_pending > 0 and (
                    not committed_once
                    or since * COMMIT_OVERHEAD >= writer.last_commit_s
                    or since >= MAX_COMMIT_INTERVAL_S
                    or writer.pending_bytes >= MAX_PENDING_BYTES
                )
            if due:
                do_commit()
            elif not kept_pending and since >= MAX_COMMIT_INTERVAL_S:
                do_commit()  # progress only (skipped seeds)
        do_commit()
    except KeyboardInterrupt:
        result.interrupted = True
        logger.warning("interrupted: committing the %d finished episodes", writer.num_pending)
        do_commit()
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()
        if env is not None:
            env.close()
        if bar is not None:
            bar.close()
    result.episodes = writer.num_episodes
    result.added = writer.num_episodes_from("oracle") - (target - remaining)
    result.elapsed_s = time.perf_counter() - t_start
    return result


# ------------------------------------------------------------------------------ merge
def merge_shards(shard_roots: list[str | Path], root: str | Path, repo_id: str, overwrite: bool = False) -> Path:
    """Join finished shard datasets (same task and schema) into ``root`` with LeRobot's merge.

    Shards are ordered by their first seed, so the result is in seed order.
    """
    from lerobot.datasets.dataset_tools import merge_datasets
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from .writer import read_manifest, repair

    root = Path(root).expanduser().absolute()
    manifests = []
    for r in shard_roots:
        m = read_manifest(Path(r))
        if m is None:
            raise RecordingRefused(f"{r} is not a dataset recorded by this tool (no manifest)")
        repair(Path(r), m)
        manifests.append((Path(r).expanduser().absolute(), m))
    base = {k: v for k, v in manifests[0][1]["identity"].items() if k != "shard"}
    for r, m in manifests:
        ident = {k: v for k, v in m["identity"].items() if k != "shard"}
        if ident != base or m["features_fingerprint"] != manifests[0][1]["features_fingerprint"]:
            raise RecordingRefused(f"shard {r} was recorded with different settings or schema than {manifests[0][0]}")
        if m["committed"]["total_episodes"] == 0:
            raise RecordingRefused(f"shard {r} holds no episode")
    manifests.sort(key=lambda rm: min(e["ravens/seed"] for e in rm[1]["episodes"]))
    if root.exists() and any(root.iterdir()):
        if not overwrite:
            raise RecordingRefused(f"merge output {root} exists; pass --overwrite to replace it")
        if not (root / "meta/info.json").is_file():
            raise RecordingRefused(f"merge output {root} is a non-empty directory that is not a dataset")
        import shutil

        shutil.rmtree(root)
    elif root.exists():
        root.rmdir()
    sources = [LeRobotDataset(m["repo_id"], root=r) for r, m in manifests]
    merge_datasets(sources, repo_id, output_dir=root, concatenate_data=False)
    import json

    from .writer import MANIFEST_FORMAT, MANIFEST_PATH, _atomic_write_json, _list_tracked, _read_tasks

    episodes, offset = [], 0
    for _r, m in manifests:
        for e in m["episodes"]:
            episodes.append({**e, "episode_index": e["episode_index"] + offset})
        offset += m["committed"]["total_episodes"]
    ident = dict(base, shard=f"merged from {len(manifests)} shards")
    manifest = {
        "format": MANIFEST_FORMAT,
        "repo_id": repo_id,
        "identity": ident,
        "features_fingerprint": manifests[0][1]["features_fingerprint"],
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "commands": [c for _r, m in manifests for c in m.get("commands", [])],
        "merged_from": [str(r) for r, _m in manifests],
        "progress": {},
        "episodes": episodes,
        "committed": {
            "total_episodes": offset,
            "total_frames": sum(m["committed"]["total_frames"] for _r, m in manifests),
            "files": _list_tracked(root),
            "info": json.loads((root / "meta/info.json").read_text()),
            "stats": json.loads((root / "meta/stats.json").read_text()),
            "tasks": _read_tasks(root),
        },
    }
    _atomic_write_json(root / MANIFEST_PATH, manifest)
    return root


__all__ = [
    "SPLIT_FIRST_SEED",
    "SEED_STEP",
    "SPLIT_INDEX_SPAN",
    "seed_for",
    "shard_plan",
    "simulate_episode",
    "record",
    "merge_shards",
    "RecordResult",
    "task_info",
]
