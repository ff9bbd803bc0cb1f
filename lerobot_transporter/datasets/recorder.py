"""Record oracle demonstrations of a Ravens task into a LeRobot v3 dataset.

Seeds (documented, disjoint, and away from ``lerobot-eval``'s default ``1000, 1001, ...``):

=========  ==========================  ====================  ==================
split      seed of episode index i     range                 env object split
=========  ==========================  ====================  ==================
train      1_000_000 + 2 i (even)      [1_000_000, 1_800_000)   ``split="train"``
val        2_000_001 + 2 i (odd)       [2_000_001, 2_800_001)   ``split="val"``
test       3_000_001 + 2 i (odd)       [3_000_001, 3_800_001)   ``split="test"``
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
        split=cfg["split"],
        oracle=cfg.get("oracle", "stochastic"),
    )


def simulate_episode(env, seed: int, include_cameras: bool, include_maps: bool = True) -> EpisodeResult:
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
        observations, actions, rewards, infos, u.task_description, u.ravens_task.max_objects, include_cameras,
        include_maps,
    )
    return EpisodeResult(int(seed), frames, total, bool(total > 0.99), len(actions), time.perf_counter() - t0)


def _worker_run(seed: int) -> EpisodeResult:
    global _ENV
    if _ENV is None:
        _ENV = _make_env(_ENV_CFG)
    return simulate_episode(_ENV, seed, _ENV_CFG["include_cameras"], _ENV_CFG.get("include_maps", True))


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
    obj = cls(split="train")
    return obj.description, int(cls.max_objects)


@dataclass
class RecordConfig:
    """One ``ravens-record`` run: what to record, from which seeds, which frames, how to
    simulate and how to write. Each field is the flag of the same name (``--split``,
    ``--commit-every`` ...). ``__post_init__`` refuses bad values with a ``RecordingRefused``
    naming the field; ``Recorder(cfg).run()`` records.
    """

    # -- what: the task and the dataset ---------------------------------------------------
    #: Task name (``lerobot_transporter.envs.TASKS``).
    task: str
    #: Kept episodes the dataset should hold (from the oracle; with ``shard``, over all shards).
    episodes: int
    #: Local dataset directory (created; a second run resumes it).
    root: str | Path
    #: Dataset repo id (``<user>/<name>``).
    repo_id: str

    # -- seeds ----------------------------------------------------------------------------
    #: Object split and seed range (``SPLIT_FIRST_SEED``): train, val or test.
    split: str = "train"
    #: Overrides the split's first seed (the step stays ``SEED_STEP``).
    first_seed: int | None = None
    #: (i, n): record shard i of n of the split's seed indices (``shard_plan``).
    shard: tuple[int, int] = (0, 1)
    #: Also keep episodes the oracle did not complete (total reward <= 0.99).
    keep_failures: bool = False
    #: Give up after this many failed seeds in a row; None = 20 x episodes + 50.
    max_failures: int | None = None

    # -- frames ---------------------------------------------------------------------------
    #: Also store the three raw RGB-D camera images.
    include_cameras: bool = False
    #: ``cameras`` (the three RGB-D cameras fused, as the paper) or ``orthographic``.
    heightmap_source: str = "cameras"
    #: Also store ``observation.environment_state`` (the env's ground-truth state, the GT-State
    #: baselines' input).
    include_state: bool = False
    #: Store the top-down colour and height maps; False (``--no-maps``, with ``include_state``) makes a
    #: dataset for the state-based policies only, much faster to load.
    include_maps: bool = True
    #: The demonstrator: ``stochastic`` (the paper's) or ``deterministic`` (pick fixed relative to
    #: the object, place relative to its target; the paper's 2DoF block-insertion table).
    oracle: str = "stochastic"

    # -- simulation -----------------------------------------------------------------------
    #: Simulator processes; the dataset does not depend on it.
    workers: int = 1
    #: Simulate in worker processes even with ``workers=1`` (writing overlaps the simulation);
    #: None = when the machine has more than one CPU. The dataset is the same either way.
    pipeline: bool | None = None

    # -- writing --------------------------------------------------------------------------
    #: Replace an existing dataset at ``root`` recorded with other settings.
    overwrite: bool = False
    #: 0 = automatic (commits take at most ``COMMIT_OVERHEAD`` of the time, at least every
    #: ``MAX_COMMIT_INTERVAL_S``; the first episode at once); k >= 1 = after every k kept
    #: episodes. A kill -9 loses only uncommitted episodes, which the next run records again.
    commit_every: int = 0
    #: The command line stored in the dataset's manifest.
    command: str | None = None
    #: Called with the writer after every commit.
    on_commit: Callable[[DemoWriter], None] | None = None
    #: Show a progress bar.
    progress: bool = True

    def __post_init__(self):
        if self.episodes < 1:
            raise RecordingRefused(f"episodes (--episodes) must be >= 1, got {self.episodes}")
        if self.workers < 1:
            raise RecordingRefused(f"workers (--workers) must be >= 1, got {self.workers}")
        if self.split not in SPLIT_FIRST_SEED:
            raise RecordingRefused(f"split (--split) must be one of {sorted(SPLIT_FIRST_SEED)}, got {self.split!r}")
        if self.heightmap_source not in HEIGHTMAP_SOURCES:
            raise RecordingRefused(
                f"heightmap_source (--heightmap-source) must be one of {HEIGHTMAP_SOURCES}, got {self.heightmap_source!r}"
            )
        if not self.include_maps and not self.include_state:
            raise RecordingRefused("include_maps=False (--no-maps) leaves no observation a policy can read: "
                                   "add include_state (--include-state)")
        from lerobot_transporter.envs.tasks.base import ORACLES

        if self.oracle not in ORACLES:
            raise RecordingRefused(f"oracle (--oracle) must be one of {ORACLES}, got {self.oracle!r}")
        i_shard, n_shards = self.shard
        if not (n_shards >= 1 and 0 <= i_shard < n_shards):
            raise RecordingRefused(f"shard (--shard) must be i/n with 0 <= i < n, got {i_shard}/{n_shards}")
        from lerobot_transporter.envs import get_task_class

        try:
            get_task_class(self.task)
        except ValueError as exc:
            raise RecordingRefused(f"task (--task): {exc}") from exc

    def identity(self, description: str) -> dict:
        """The dataset manifest's identity of this recording (``DemoWriter.open``); a resumed
        dataset must agree on it. The split is stored under ``seed_split``."""
        return {
            "task": self.task,
            "task_description": description,
            "heightmap_source": self.heightmap_source,
            "include_cameras": bool(self.include_cameras),
            "seed_split": self.split,
            "first_seed": seed_for(self.split, 0, self.first_seed),
            "seed_step": SEED_STEP,
            "shard": f"{self.shard[0]}/{self.shard[1]}",
            "keep_failures": bool(self.keep_failures),
            "source": "oracle",
            **({"include_state": True} if self.include_state else {}),
            **({"include_maps": False} if not self.include_maps else {}),
            **({"oracle": self.oracle} if self.oracle != "stochastic" else {}),
        }

    def env_config(self) -> dict:
        """What a worker needs to build its env (``_make_env``); plain and picklable."""
        return {
            "task": self.task,
            "include_state": bool(self.include_state),
            "include_maps": bool(self.include_maps),
            "oracle": self.oracle,
            "heightmap_source": self.heightmap_source,
            "include_cameras": bool(self.include_cameras),
            "split": self.split,
        }


class Recorder:
    """The recording pipeline of one ``RecordConfig``: ``run()`` opens (or resumes) the dataset,
    hands seeds in order to the simulation (worker processes, or this process), writes the kept
    episodes in seed order and commits as it goes (see the module docstring).

    Between ``run``'s steps the state lives here: the writer, the window of seeds handed out,
    the commit bookkeeping and the ``RecordResult`` being filled in.
    """

    def __init__(self, cfg: RecordConfig):
        self.cfg = cfg

    # ---------------------------------------------------------------- the run
    def run(self) -> RecordResult:
        """Record until the dataset holds ``cfg.episodes`` oracle episodes (this shard's share);
        Ctrl-C commits the finished episodes and returns with ``interrupted``."""
        cfg = self.cfg
        description, max_objects = task_info(cfg.task)
        self.target, first_index, self.end_index = shard_plan(cfg.episodes, cfg.shard)
        features = build_features(max_objects, cfg.include_cameras, cfg.include_state, cfg.include_maps)
        # Appends to any dataset of the same task and frame settings (e.g. one the teleop recorder
        # created); this recorder's own settings (seeds, shard) must match when it resumes.
        self.writer = DemoWriter.open(cfg.root, cfg.repo_id, features, cfg.identity(description),
                                      overwrite=cfg.overwrite, command=cfg.command, compat_keys=COMPAT_KEYS)
        writer = self.writer
        t_start = time.perf_counter()
        self.next_index = int(writer.progress.get("next_seed_index", first_index))
        self.result = result = RecordResult(Path(writer.root), writer.num_episodes, 0, 0, 0, 0.0, 0.0, 0.0,
                                            writer.repaired)
        if self.target == 0:
            return result
        # Only the oracle's own episodes count towards --episodes (teleop ones may share the root).
        remaining = self.target - writer.num_episodes_from("oracle")
        if remaining <= 0:
            logger.info("%s already holds %d oracle episodes (>= %d): nothing to do", writer.root,
                        self.target - remaining, self.target)
            result.elapsed_s = time.perf_counter() - t_start
            return result
        self.max_failures = 20 * self.target + 50 if cfg.max_failures is None else cfg.max_failures

        self._open_progress_bar(remaining)
        self._start_simulation()
        self.window: deque = deque()
        self.seed_iter = iter(range(self.next_index, self.end_index))
        self.last_commit = time.perf_counter()
        self.committed_once = False
        self.kept_pending = 0
        self.failures_in_a_row = 0
        self.pending_index = self.next_index
        try:
            self._refill()
            while self.window and writer.num_episodes_from("oracle") + writer.num_pending < self.target:
                idx, handle = self.window.popleft()
                res = handle.get() if self.pool is not None else simulate_episode(self.env, handle, cfg.include_cameras,
                                                                                    cfg.include_maps)
                self._refill()
                self._take(idx, res)
                since = time.perf_counter() - self.last_commit
                if self._commit_due(since):
                    self._commit()
                elif not self.kept_pending and since >= MAX_COMMIT_INTERVAL_S:
                    self._commit()  # progress only (skipped seeds)
            self._commit()
        except KeyboardInterrupt:
            result.interrupted = True
            logger.warning("interrupted: committing the %d finished episodes", writer.num_pending)
            self._commit()
        finally:
            self._close()
        result.episodes = writer.num_episodes
        result.added = writer.num_episodes_from("oracle") - (self.target - remaining)
        result.elapsed_s = time.perf_counter() - t_start
        return result

    # ---------------------------------------------------------------- simulation
    def _start_simulation(self) -> None:
        """A pool of worker processes (``workers > 1`` or pipelined), else an env in this process."""
        cfg = self.cfg
        self.pool = None
        self.env = None
        pipeline = cfg.pipeline
        if pipeline is None:
            pipeline = (os.cpu_count() or 1) > 1
        if cfg.workers > 1 or pipeline:
            ctx = mp.get_context("spawn")
            self.pool = ctx.Pool(cfg.workers, initializer=_init_worker, initargs=(cfg.env_config(),))
        else:
            self.env = _make_env(cfg.env_config())

    def _submit(self) -> bool:
        """Hand out the next seed (to the pool, or queue it for this process); False when none is left."""
        idx = next(self.seed_iter, None)
        if idx is None:
            return False
        seed = seed_for(self.cfg.split, idx, self.cfg.first_seed)
        if self.pool is not None:
            self.window.append((idx, self.pool.apply_async(_worker_run, (seed,))))
        else:
            self.window.append((idx, seed))
        return True

    def _lookahead(self) -> int:
        """Episodes to keep handed out: enough that the workers do not run dry while the main
        process commits (a commit's length grows with the dataset; the workers then idle)."""
        if self.pool is None:
            return 1
        workers = self.cfg.workers
        if self.cfg.include_cameras:
            return 2 * workers
        per = LOOKAHEAD_PER_WORKER
        result, writer = self.result, self.writer
        if result.tried and result.sim_s > 0 and writer.last_commit_s > 0:
            # a worker simulates 1.5 x the last commit's duration in this many episodes
            per = max(per, math.ceil(1.5 * writer.last_commit_s / (result.sim_s / result.tried)) + 1)
        return min(per, MAX_LOOKAHEAD_PER_WORKER) * workers

    def _refill(self) -> None:
        while len(self.window) < self._lookahead() and self._submit():
            pass

    # ---------------------------------------------------------------- writing
    def _take(self, idx: int, res: EpisodeResult) -> None:
        """Account for one simulated seed: write its episode if kept, else count the failure."""
        result = self.result
        result.tried += 1
        result.sim_s += res.sim_s
        self.pending_index = idx + 1
        if (res.success or self.cfg.keep_failures) and res.steps >= 1:
            self.writer.add_episode(
                res.frames,
                EpisodeMeta(seed=res.seed, split=self.cfg.split, total_reward=res.total_reward, success=res.success),
            )
            self.kept_pending += 1
            self.failures_in_a_row = 0
            if self.bar is not None:
                self.bar.update(1)
        else:
            result.failures_skipped += 1
            self.failures_in_a_row += 1
            if self.bar is not None:
                self.bar.set_postfix_str(f"skipped {result.failures_skipped} failed seeds")
            if self.failures_in_a_row > self.max_failures:
                raise RuntimeError(
                    f"{self.cfg.task}: the oracle failed on {self.failures_in_a_row} seeds in a row; giving up"
                )

    def _commit_due(self, since: float) -> bool:
        """Whether the kept episodes are to be committed now, ``since`` seconds after the last commit."""
        if self.cfg.commit_every > 0:
            return self.kept_pending >= self.cfg.commit_every
        writer = self.writer
        return self.kept_pending > 0 and (
            not self.committed_once
            or since * COMMIT_OVERHEAD >= writer.last_commit_s
            or since >= MAX_COMMIT_INTERVAL_S
            or writer.pending_bytes >= MAX_PENDING_BYTES
        )

    def _commit(self) -> None:
        """Commit the written episodes with the seed index to resume from."""
        t0 = time.perf_counter()
        self.writer.commit(progress={**self.writer.progress, "next_seed_index": self.pending_index})
        self.result.commit_s += time.perf_counter() - t0
        self.last_commit = time.perf_counter()
        self.committed_once = True
        self.kept_pending = 0
        if self.cfg.on_commit is not None:
            self.cfg.on_commit(self.writer)

    # ---------------------------------------------------------------- progress and shutdown
    def _open_progress_bar(self, remaining: int) -> None:
        self.bar = None
        if self.cfg.progress:
            from tqdm import tqdm

            self.bar = tqdm(total=self.target, initial=self.target - remaining,
                            desc=f"{self.cfg.task} [{self.cfg.split}]", unit="ep", dynamic_ncols=True)

    def _close(self) -> None:
        if self.pool is not None:
            self.pool.terminate()
            self.pool.join()
        if self.env is not None:
            self.env.close()
        if self.bar is not None:
            self.bar.close()


def record(task: str, episodes: int, root: str | Path, repo_id: str, **fields) -> RecordResult:
    """Record (or continue recording) ``episodes`` kept oracle episodes into ``root``:
    ``Recorder(RecordConfig(task, episodes, root, repo_id, **fields)).run()``; ``fields`` are
    ``RecordConfig``'s (``split``, ``workers``, ``shard``, ``commit_every``, ``pipeline`` ...).

    ``seed_split`` is the deprecated name of ``split`` (warns).
    """
    if "seed_split" in fields:
        from lerobot_transporter.envs.tasks.base import resolve_split

        fields["split"] = resolve_split(fields.get("split", "train"), fields.pop("seed_split"), "train", "record",
                                        alias="seed_split")
    return Recorder(RecordConfig(task, episodes, root, repo_id, **fields)).run()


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
    "RecordConfig",
    "Recorder",
    "merge_shards",
    "RecordResult",
    "task_info",
]
