"""Generated simulator assets (URDFs and OBJ meshes), made by the project's own code.

Nothing is shipped as a file: :func:`ensure_assets` runs every generator once into a cache
folder and later calls just return it. Importing this package imports numpy only (never
pybullet).

Cache folder: ``$LEROBOT_TRANSPORTER_ASSETS`` when set, else
``~/.cache/lerobot_transporter/assets-<hash>``, where the hash covers the source of the
generator modules and their helpers (so editing a generator moves the cache to a new
folder; older folders are left in place).
Generation writes into a temporary folder beside the root and renames it into place, so
several processes may call :func:`ensure_assets` at once: one rename wins, the others
discard their copy and use the winner's.

Adding a generator: put a module in this package with ``generate(root: Path)`` writing its
files under ``root`` (e.g. ``root / "kits" / ...``) and add its name to ``GENERATORS``.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import shutil
import tempfile
from functools import lru_cache
from pathlib import Path

#: Bump to force regeneration even when no generator source changed.
ASSETS_VERSION = "1"
#: Environment variable naming the asset root (used as is, no hash suffix).
ENV_VAR = "LEROBOT_TRANSPORTER_ASSETS"
#: Modules of this package whose ``generate(root)`` ``ensure_assets`` runs, in order.
GENERATORS: list[str] = ["ur5e", "bowl", "kit_shapes"]
#: File written last into a complete asset root.
MANIFEST = "manifest.json"

_PKG_DIR = Path(__file__).resolve().parent
_READY: set[tuple[Path, str]] = set()  # (root, source hash) known complete in this process


#: Shared helper modules whose source is part of the cache hash (besides GENERATORS).
_HASHED_HELPERS = ("__init__", "meshes", "urdf")


@lru_cache(maxsize=8)
def _source_hash(generators: tuple[str, ...]) -> str:
    h = hashlib.sha256(ASSETS_VERSION.encode())
    for name in sorted(set(_HASHED_HELPERS + generators)):
        h.update(name.encode())
        h.update((_PKG_DIR / f"{name}.py").read_bytes())
    return h.hexdigest()[:12]


def source_hash() -> str:
    """Short hash of the asset version and the source of the generators (``GENERATORS``)
    and of the helpers they use (this file, ``meshes``, ``urdf``)."""
    return _source_hash(tuple(GENERATORS))


def default_root() -> Path:
    """The asset root used when none is given (see the module docstring)."""
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).expanduser()
    return Path.home() / ".cache" / "lerobot_transporter" / f"assets-{source_hash()}"


def _is_complete(root: Path, digest: str) -> bool:
    try:
        data = json.loads((root / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    return data.get("source_hash") == digest


def _generate_into(tmp: Path, digest: str) -> None:
    files = []
    for name in GENERATORS:
        module = importlib.import_module(f"{__name__}.{name}")
        module.generate(tmp)
    for path in sorted(tmp.rglob("*")):
        if path.is_file():
            files.append(path.relative_to(tmp).as_posix())
    manifest = {"source_hash": digest, "version": ASSETS_VERSION, "generators": GENERATORS, "files": files}
    (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")


def ensure_assets(root: Path | str | None = None) -> Path:
    """Generate every static asset into ``root`` (default :func:`default_root`) unless it
    is already complete; return the root.

    Idempotent and safe under concurrency: files are generated in a temporary folder next
    to ``root`` and renamed into place atomically; when another process wins the race its
    copy is used. An existing root whose manifest is from other generator sources is
    replaced (moved aside, then deleted). A non-empty root folder without a manifest is
    never overwritten: that raises ``RuntimeError``.
    """
    root = Path(root).expanduser() if root is not None else default_root()
    root = root.absolute()
    digest = source_hash()
    if (root, digest) in _READY:
        return root
    if _is_complete(root, digest):
        _READY.add((root, digest))
        return root
    if root.exists() and not (root / MANIFEST).exists() and any(root.iterdir()):
        raise RuntimeError(
            f"asset root {root} exists, is not empty and holds no {MANIFEST}: refusing to write "
            f"into it; point {ENV_VAR} at an empty or new folder"
        )
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{root.name}.tmp-", dir=root.parent))
    os.chmod(tmp, 0o755)  # mkdtemp makes it private; the cache is plain readable files
    try:
        _generate_into(tmp, digest)
        for _attempt in range(3):
            try:
                os.rename(tmp, root)  # atomic; replaces an empty folder, fails on a full one
                break
            except OSError:
                if _is_complete(root, digest):
                    break  # another process won the race: use its copy
                if (root / MANIFEST).exists():
                    # A stale root from other generator sources: move it aside, retry.
                    trash = Path(tempfile.mkdtemp(prefix=f".{root.name}.old-", dir=root.parent))
                    try:
                        os.rename(root, trash / "old")
                    except OSError:
                        pass
                    shutil.rmtree(trash, ignore_errors=True)
                    continue
                raise
        else:
            if not _is_complete(root, digest):
                raise RuntimeError(f"could not install generated assets into {root}")
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    if not _is_complete(root, digest):
        raise RuntimeError(f"asset root {root} is incomplete after generation")
    _READY.add((root, digest))
    return root


def asset_path(relative: str | Path) -> Path:
    """Absolute path of a generated asset, e.g. ``asset_path("ur5e/ur5e_suction.urdf")``.

    Generates the default asset root on first use.
    """
    path = ensure_assets() / relative
    if not path.exists():
        raise FileNotFoundError(f"no generated asset {relative!s} under {path.parent}")
    return path


__all__ = ["ensure_assets", "asset_path", "default_root", "source_hash", "ENV_VAR", "GENERATORS"]
