"""``DemoWriter``: append episodes to a LeRobot v3 dataset safely (oracle and teleop recorders).

The dataset at ``root`` is a plain LeRobot v3 dataset written by LeRobot's own
``LeRobotDataset.create`` / ``resume`` / ``add_frame`` / ``save_episode`` / ``finalize``.
What this module adds is crash safety, a schema check and per-episode metadata:

Commit protocol
---------------
LeRobot keeps its parquet writers open until ``finalize()`` and rewrites ``info.json`` /
``stats.json`` in place, so a process killed while a LeRobot session is open leaves footer-less,
unreadable parquet files in ``root``. Therefore nothing is ever written into ``root`` by an open
LeRobot session. Between two commits, episodes go into a scratch session:

1. the first ``add_episode`` after a commit builds a scratch copy of the dataset in
   ``root/.ravens/commit``: the finished data and episode files are *hard links* (LeRobot never
   modifies them after ``finalize``; a resumed session only adds new files), the small
   ``info.json`` / ``stats.json`` / ``tasks.parquet`` are copied;
2. one LeRobot session runs there: ``resume``, then ``add_frame``/``save_episode`` as each
   episode is added (the episode's frames are also kept in memory until the commit, to rebuild
   the session if a write is interrupted); ``commit()`` calls ``finalize`` and adds the
   per-episode metadata columns to the new ``meta/episodes`` files;
3. ``commit()`` publishes: moves the new (complete) parquet files into ``root`` with atomic renames, then
   atomically replaces ``stats.json``, ``tasks.parquet`` and last ``info.json`` (LeRobot's view
   of the commit), then writes the manifest ``meta/ravens_recording.json`` (the tool's view).

A plain ``LeRobotDataset(root)`` therefore never meets a partial file. After a kill -9 the next
``DemoWriter.open`` repairs: it deletes ``root/.ravens``, LeRobot's ``images/`` staging and any
data/episode file the manifest does not list, and restores ``info.json`` / ``stats.json`` /
``tasks.parquet`` from the manifest's snapshot; episodes not committed are simply recorded again
(recording is deterministic per seed).

Per-episode metadata
--------------------
Extra columns in LeRobot's own ``meta/episodes/*.parquet`` (see ``features.EPISODE_COLUMNS``):
``ravens/seed``, ``ravens/split``, ``ravens/total_reward``, ``ravens/success``,
``ravens/source`` (``oracle`` / ``teleop``), ``ravens/operator``. LeRobot loads them with the
metadata (``ds.meta.episodes[i]["ravens/seed"]``) and its ``merge_datasets`` carries them. The
manifest keeps a copy, with the recording settings and the commands that wrote the dataset.

Imports lerobot (and so torch) lazily; pybullet never.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .features import DATASET_FPS, EPISODE_COLUMNS, describe_schema_difference, features_fingerprint

logger = logging.getLogger(__name__)

MANIFEST_PATH = "meta/ravens_recording.json"
MANIFEST_FORMAT = "lerobot-transporter/recording-1"
WORK_DIR = ".ravens"
_COPIED_META = ("meta/info.json", "meta/stats.json", "meta/tasks.parquet")
_TRACKED_DIRS = ("data", "meta/episodes")


class RecordingRefused(Exception):
    """A dataset root that cannot be written as asked (message says why and what to do)."""



#: Fewest frames an episode may have. LeRobot 0.6.1 computes per-episode stats of a
#: 1-frame episode with other shapes and dtypes than of longer ones (bool/int min/max, 2-D
#: arrays such as the height map), which breaks stats aggregation and merging.
MIN_FRAMES = 2

@dataclass
class EpisodeMeta:
    """Per-episode metadata stored in the ``ravens/*`` columns of ``meta/episodes``."""

    seed: int
    split: str
    total_reward: float
    success: bool
    source: str = "oracle"
    operator: str = ""

    def as_columns(self) -> dict[str, Any]:
        return {
            "ravens/seed": int(self.seed),
            "ravens/split": str(self.split),
            "ravens/total_reward": float(self.total_reward),
            "ravens/success": bool(self.success),
            "ravens/source": str(self.source),
            "ravens/operator": str(self.operator),
        }


# ------------------------------------------------------------------------------------ helpers
#: Identity keys that decide whether two recordings can share one dataset (the frames they
#: produce have the same meaning). The other identity keys are one source's recording
#: settings (seed range, shard, ...), checked only when that source resumes.
COMPAT_KEYS = ("task", "task_description", "heightmap_source", "include_cameras")


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _atomic_write_json(path: Path, obj: Any) -> None:
    _atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=False) + "\n").encode())


def _list_tracked(root: Path) -> list[str]:
    out = []
    for sub in _TRACKED_DIRS:
        base = root / sub
        if base.is_dir():
            out += [p.relative_to(root).as_posix() for p in base.rglob("*") if p.is_file()]
    return sorted(out)


def read_manifest(root: Path) -> dict | None:
    path = Path(root) / MANIFEST_PATH
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RecordingRefused(f"{path} is unreadable ({exc}); cannot resume this dataset safely") from exc


def _check_writable(root: Path) -> None:
    probe_dir = root if root.exists() else next((p for p in root.parents if p.exists()), None)
    if probe_dir is None or not probe_dir.is_dir():
        raise RecordingRefused(f"root {root}: no existing parent directory to create it in")
    if not os.access(probe_dir, os.W_OK | os.X_OK):
        raise RecordingRefused(f"root {root}: directory {probe_dir} is not writable")
    if root.exists() and not root.is_dir():
        raise RecordingRefused(f"root {root} exists and is not a directory")


def repair(root: Path, manifest: dict) -> list[str]:
    """Roll ``root`` back to the manifest's last commit. Returns what was done (for logs)."""
    root = Path(root)
    actions = []
    for leftover in (root / WORK_DIR, root / "images"):
        if leftover.exists():
            shutil.rmtree(leftover)
            actions.append(f"removed {leftover.relative_to(root)}/")
    committed = set(manifest["committed"]["files"])
    for rel in _list_tracked(root):
        if rel not in committed:
            (root / rel).unlink()
            actions.append(f"removed uncommitted {rel}")
    missing = [rel for rel in committed if not (root / rel).is_file()]
    if missing:
        raise RecordingRefused(
            f"root {root}: committed files are missing ({', '.join(missing[:3])}...); the dataset was "
            "modified outside this tool. Re-record it with --overwrite."
        )
    snap = manifest["committed"]
    for rel, key in (("meta/info.json", "info"), ("meta/stats.json", "stats")):
        want = snap.get(key)
        if want is None:
            continue
        path = root / rel
        try:
            have = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            have = None
        if have != want:
            _atomic_write_json(path, want)
            actions.append(f"restored {rel}")
    if snap.get("tasks") is not None:
        import pandas as pd

        path = root / "meta/tasks.parquet"
        want = list(snap["tasks"])
        try:
            have = list(pd.read_parquet(path).index)
        except Exception:  # noqa: BLE001 - a torn file is exactly what is being repaired
            have = None
        if have != want:
            _write_tasks(path, want)
            actions.append("restored meta/tasks.parquet")
    for tmp in (root / "meta").glob(".*.tmp-*"):
        tmp.unlink()
        actions.append(f"removed {tmp.relative_to(root)}")
    return actions


def _write_tasks(path: Path, tasks: list[str]) -> None:
    import pandas as pd

    df = pd.DataFrame({"task_index": range(len(tasks))}, index=pd.Index(tasks, name="task"))
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    df.to_parquet(tmp)
    os.replace(tmp, path)


def _read_tasks(root: Path) -> list[str] | None:
    path = root / "meta/tasks.parquet"
    if not path.is_file():
        return None
    import pandas as pd

    df = pd.read_parquet(path).sort_values("task_index")
    return list(df.index)


# ------------------------------------------------------------------------------------ writer
class DemoWriter:
    """Open (create or resume) a Ravens LeRobot dataset, append episodes, commit them safely.

    Typical use (the oracle recorder; a teleop recorder does the same with ``source="teleop"``)::

        w = DemoWriter.open(root, "user/ravens_block_insertion", features, identity={...})
        w.add_episode(frames, EpisodeMeta(seed=..., split="train", total_reward=1.0, success=True))
        w.commit(progress={"next_seed_index": 1})
        w.close()

    ``identity`` is a JSON-able dict (task, recording settings) that must match on resume;
    ``features`` must match the existing feature schema. Either mismatch is refused unless
    ``overwrite=True`` (which deletes the old dataset, and only one that looks like a dataset).
    """

    def __init__(self, root: Path, repo_id: str, features: dict, manifest: dict):
        self.root = Path(root)
        self.repo_id = repo_id
        self.features = features
        self.manifest = manifest
        self._pending: list[tuple[list[dict], EpisodeMeta]] = []
        self.pending_bytes = 0
        self.last_commit_s = 0.0
        # the open scratch session of the next commit (see add_episode)
        self._ds = None
        self._first_index = 0
        self._written = 0
        self._broken = False
        self._open_s = 0.0

    # ---------------------------------------------------------------- open
    @classmethod
    def open(
        cls,
        root: str | Path,
        repo_id: str,
        features: dict,
        identity: dict,
        overwrite: bool = False,
        command: str | None = None,
        compat_keys: tuple[str, ...] | None = None,
    ) -> DemoWriter:
        """Create ``root`` or reopen it for appending.

        With ``compat_keys=None`` an existing dataset must have been created with exactly
        ``identity``. With ``compat_keys`` (e.g. ``COMPAT_KEYS``) only those keys must match the
        dataset's identity, so a second source (the oracle recorder on a teleop dataset) can
        append; the rest of ``identity`` is that source's settings, kept in the manifest under
        ``source_identity[identity["source"]]`` and checked when the same source resumes.
        """
        root = Path(root).expanduser().absolute()
        _check_writable(root)
        fingerprint = features_fingerprint(features)
        exists = root.is_dir() and any(root.iterdir())
        if exists:
            manifest = read_manifest(root)
            looks_like_dataset = (root / "meta/info.json").is_file()
            if overwrite:
                if manifest is None and not looks_like_dataset:
                    raise RecordingRefused(
                        f"root {root} is a non-empty directory that is not a LeRobot dataset; "
                        "refusing to delete it even with --overwrite. Choose an empty or new directory."
                    )
                shutil.rmtree(root)
                exists = False
            elif manifest is None:
                what = "a LeRobot dataset not recorded by this tool" if looks_like_dataset else "a non-empty directory"
                raise RecordingRefused(
                    f"root {root} is {what}; refusing to write into it. Pass --overwrite to replace it "
                    "(datasets only) or choose another --root."
                )
            else:
                cls._check_compatible(root, manifest, features, fingerprint, identity, compat_keys)
                actions = repair(root, manifest)
                for a in actions:
                    logger.warning("repair %s: %s", root, a)
                if command:
                    manifest.setdefault("commands", []).append(command)
                manifest["repo_id"] = repo_id
                w = cls(root, repo_id, features, manifest)
                w.repaired = actions
                return w
        w = cls._create(root, repo_id, features, fingerprint, identity, command)
        w.repaired = []
        return w

    @staticmethod
    def _check_compatible(root: Path, manifest: dict, features: dict, fingerprint: str, identity: dict,
                          compat_keys: tuple[str, ...] | None = None) -> None:
        if manifest.get("format") != MANIFEST_FORMAT:
            raise RecordingRefused(f"root {root}: unknown manifest format {manifest.get('format')!r}")
        old = manifest.get("identity", {})
        if compat_keys is None:
            keys = sorted(set(old) | set(identity))
        else:
            keys = list(compat_keys)
            source = identity.get("source")
            settings = {k: v for k, v in identity.items() if k not in compat_keys}
            if old.get("source") == source:
                prev = {k: v for k, v in old.items() if k not in compat_keys}
            else:
                prev = manifest.get("source_identity", {}).get(source)
            if prev is not None:
                keys += sorted(set(prev) | set(settings))
                old = {**{k: old.get(k) for k in compat_keys}, **prev}
            else:  # a new source on this dataset: remember its settings for its resumes
                manifest.setdefault("source_identity", {})[source] = settings
        diffs = [
            f"  {k}: existing {old.get(k)!r} != requested {identity.get(k)!r}"
            for k in keys
            if old.get(k) != identity.get(k)
        ]
        if diffs:
            raise RecordingRefused(
                f"root {root} holds a dataset recorded with different settings:\n" + "\n".join(diffs)
                + "\nPass --overwrite to replace it, or choose another --root."
            )
        if manifest.get("features_fingerprint") != fingerprint:
            info = json.loads((root / "meta/info.json").read_text())
            raise RecordingRefused(
                f"root {root} has a different feature schema:\n"
                + describe_schema_difference(features, info.get("features", {}))
                + "\nPass --overwrite to replace it, or choose another --root."
            )

    @classmethod
    def _create(cls, root, repo_id, features, fingerprint, identity, command) -> DemoWriter:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        root.parent.mkdir(parents=True, exist_ok=True)
        tmp = root.with_name(f".{root.name}.creating-{os.getpid()}")
        if tmp.exists():
            shutil.rmtree(tmp)
        ds = LeRobotDataset.create(repo_id, DATASET_FPS, features, root=tmp, use_videos=False)
        ds.finalize()
        manifest = {
            "format": MANIFEST_FORMAT,
            "repo_id": repo_id,
            "identity": identity,
            "features_fingerprint": fingerprint,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "commands": [command] if command else [],
            "progress": {},
            "episodes": [],
            "committed": {
                "total_episodes": 0,
                "total_frames": 0,
                "files": _list_tracked(tmp),
                "info": json.loads((tmp / "meta/info.json").read_text()),
                "stats": None,
                "tasks": None,
            },
        }
        _atomic_write_json(tmp / MANIFEST_PATH, manifest)
        if root.exists():  # an empty directory
            root.rmdir()
        os.replace(tmp, root)
        return cls(root, repo_id, features, manifest)

    # ---------------------------------------------------------------- state
    @property
    def num_episodes(self) -> int:
        """Committed episodes."""
        return int(self.manifest["committed"]["total_episodes"])

    def num_episodes_from(self, source: str) -> int:
        """Committed episodes recorded by ``source`` (``"oracle"`` or ``"teleop"``)."""
        return sum(1 for e in self.manifest.get("episodes", []) if e.get("ravens/source") == source)

    @property
    def num_pending(self) -> int:
        return len(self._pending)

    @property
    def progress(self) -> dict:
        return dict(self.manifest.get("progress", {}))

    @property
    def episodes(self) -> list[dict]:
        """Committed episodes' metadata (index, length and the ``ravens/*`` fields)."""
        return list(self.manifest.get("episodes", []))

    # ---------------------------------------------------------------- write
    def add_episode(self, frames: list[dict], meta: EpisodeMeta) -> None:
        """Add one episode (a list of LeRobot frames, ``task`` included); ``commit`` publishes it.

        The episode is written at once into the scratch session of the next commit (LeRobot's
        ``add_frame`` / ``save_episode`` in ``root/.ravens/commit``, opened on the first
        episode after a commit), so that work overlaps whatever the caller does next and the
        commit is left with LeRobot's ``finalize`` and the publishing. The frames are also kept
        in memory until the commit: an interrupted write (Ctrl-C inside ``save_episode``) marks
        the session broken and the next ``add_episode`` or ``commit`` rebuilds it from them. A
        frame LeRobot refuses raises here and drops only its own episode.
        """
        if len(frames) < MIN_FRAMES:
            raise ValueError(
                f"an episode needs at least {MIN_FRAMES} frames (one action and the final observation), "
                f"got {len(frames)}"
            )
        nbytes = sum(v.nbytes for f in frames for v in f.values() if isinstance(v, np.ndarray))
        self._pending.append((frames, meta))
        self.pending_bytes += nbytes
        done = False
        try:
            if self._broken or self._written != len(self._pending) - 1:
                self._rebuild_session(self._pending[:-1])
            self._write_into_session(frames)
            done = True
        except Exception:
            # a frame LeRobot refuses: drop the episode (the session it half-entered is rebuilt)
            self._pending.pop()
            self.pending_bytes -= nbytes
            raise
        finally:
            if not done:
                self._broken = True  # also on KeyboardInterrupt, which keeps the episode pending

    def _open_session(self):
        """A LeRobot session resumed on a scratch copy of the committed dataset (step 1 of the
        commit protocol)."""
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        t0 = time.perf_counter()
        root = self.root
        scratch = root / WORK_DIR / "commit"
        if scratch.exists():
            shutil.rmtree(scratch)
        for rel in self.manifest["committed"]["files"]:
            dst = scratch / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            os.link(root / rel, dst)
        for rel in _COPIED_META:
            if (root / rel).is_file():
                (scratch / rel).parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(root / rel, scratch / rel)
        self._ds = LeRobotDataset.resume(self.repo_id, root=scratch)
        self._first_index = self._ds.meta.total_episodes
        self._written = 0
        self._open_s = time.perf_counter() - t0
        return self._ds

    def _write_into_session(self, frames: list[dict]) -> None:
        ds = self._ds if self._ds is not None else self._open_session()
        for frame in frames:
            ds.add_frame(dict(frame))
        ds.save_episode()
        self._written += 1

    def _rebuild_session(self, episodes) -> None:
        self._drop_session()
        for frames, _meta in episodes:
            self._write_into_session(frames)

    def _drop_session(self) -> None:
        self._ds = None
        self._written = 0
        self._broken = False
        shutil.rmtree(self.root / WORK_DIR, ignore_errors=True)

    def discard_pending(self) -> None:
        """Forget the episodes added since the last commit (and their scratch session)."""
        self._pending.clear()
        self.pending_bytes = 0
        if self._ds is not None or self._broken:
            self._drop_session()

    def commit(self, progress: dict | None = None) -> int:
        """Publish the episodes added since the last commit into ``root`` atomically; returns how
        many were written.

        ``progress`` (JSON-able) is stored in the manifest with the commit (the oracle recorder
        keeps the next seed index there); a commit with no pending episode only updates it.
        ``last_commit_s`` is then the commit's duration plus the opening of its session.
        """
        t0 = time.perf_counter()
        if progress is not None:
            self.manifest["progress"] = dict(progress)
        if not self._pending:
            _atomic_write_json(self.root / MANIFEST_PATH, self.manifest)
            return 0
        import pandas as pd

        root = self.root
        try:
            if self._broken or self._ds is None or self._written != len(self._pending):
                self._rebuild_session(self._pending)  # after an interrupted write
            ds, first_index, scratch = self._ds, self._first_index, root / WORK_DIR / "commit"
            committed = list(self.manifest["committed"]["files"])
            ds.finalize()
        except BaseException:
            self._broken = True  # the next commit rebuilds the session from the kept frames
            raise
        self._ds = None
        new_files = [rel for rel in _list_tracked(scratch) if rel not in set(committed)]
        # per-episode metadata: extra columns in the new meta/episodes files
        extra = {first_index + k: m.as_columns() for k, (_f, m) in enumerate(self._pending)}
        for rel in new_files:
            if not rel.startswith("meta/episodes/"):
                continue
            path = scratch / rel
            df = pd.read_parquet(path)
            for col in EPISODE_COLUMNS:
                df[col] = [extra[int(i)][col] for i in df["episode_index"]]
            tmp = path.with_name(path.name + ".tmp")
            df.to_parquet(tmp)
            os.replace(tmp, path)
        # publish: new complete files first, then LeRobot's small metadata, info.json last
        for rel in new_files:
            (root / rel).parent.mkdir(parents=True, exist_ok=True)
            os.replace(scratch / rel, root / rel)
        for rel in ("meta/stats.json", "meta/tasks.parquet", "meta/info.json"):
            if (scratch / rel).is_file():
                os.replace(scratch / rel, root / rel)
        info = json.loads((root / "meta/info.json").read_text())
        lengths = []
        for rel in new_files:
            if rel.startswith("meta/episodes/"):
                df = pd.read_parquet(root / rel, columns=["episode_index", "length"])
                lengths += list(zip(df["episode_index"].tolist(), df["length"].tolist()))
        length_of = dict(lengths)
        for k, (_f, m) in enumerate(self._pending):
            idx = first_index + k
            self.manifest["episodes"].append({"episode_index": idx, "length": int(length_of[idx]), **m.as_columns()})
        self.manifest["committed"] = {
            "total_episodes": int(info["total_episodes"]),
            "total_frames": int(info["total_frames"]),
            "files": sorted(committed + new_files),
            "info": info,
            "stats": json.loads((root / "meta/stats.json").read_text()),
            "tasks": _read_tasks(root),
        }
        _atomic_write_json(root / MANIFEST_PATH, self.manifest)
        n = len(self._pending)
        self._pending.clear()
        self.pending_bytes = 0
        self._drop_session()
        self.last_commit_s = time.perf_counter() - t0 + self._open_s
        return n

    def close(self, commit: bool = True) -> None:
        """Commit what is pending (unless ``commit=False``, which drops it)."""
        if commit and self._pending:
            self.commit()
        self.discard_pending()


__all__ = ["COMPAT_KEYS", "DemoWriter", "EpisodeMeta", "RecordingRefused", "repair", "read_manifest", "MANIFEST_PATH"]
