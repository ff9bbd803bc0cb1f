"""scripts/setup.sh refuses early, with a clear message, when the disk cannot hold the install.

The install (torch's CUDA build and lerobot) peaks at about 9 GB. Without the check a full disk
surfaces only as pip's ``[Errno 28] No space left on device`` after minutes of work. The tests
run a copy of the script in an empty folder with a fake ``df`` first on PATH, so nothing is
created or installed.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SETUP = ROOT / "scripts" / "setup.sh"

pytestmark = pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")


def _fake_df(bin_dir: Path, free_mb: int) -> None:
    """A ``df`` that reports one filesystem, /dev/fake, with ``free_mb`` MB available."""
    script = bin_dir / "df"
    script.write_text(
        "#!/bin/sh\n"
        "echo 'Filesystem 1048576-blocks Used Available Capacity Mounted on'\n"
        f"echo '/dev/fake 100000 1000 {free_mb} 1% /'\n"
    )
    script.chmod(script.stat().st_mode | stat.S_IEXEC)


def _run_setup(tmp_path: Path, free_mb: int, **env_extra: str) -> subprocess.CompletedProcess:
    project = tmp_path / "project"
    (project / "scripts").mkdir(parents=True)
    shutil.copy(SETUP, project / "scripts" / "setup.sh")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    _fake_df(bin_dir, free_mb)
    for tool in ("dirname", "awk"):  # all the script runs before it looks for Python
        os.symlink(shutil.which(tool), bin_dir / tool)
    # Only those tools are on PATH, so no Python >= 3.12 (nor pyenv) can be found: a run past
    # the disk check stops at once at "no Python >= 3.12 found" and builds nothing.
    env = {"PATH": str(bin_dir), "HOME": str(tmp_path), "PYTHON": "", **env_extra}
    return subprocess.run([shutil.which("bash"), str(project / "scripts" / "setup.sh")], env=env,
                          capture_output=True, text=True, timeout=60)


def test_setup_refuses_when_disk_is_nearly_full(tmp_path):
    res = _run_setup(tmp_path, free_mb=287)
    assert res.returncode == 1
    assert "only 287 MB free" in res.stderr
    assert "9500 MB" in res.stderr
    assert "LEROBOT_TRANSPORTER_SKIP_DISK_CHECK=1" in res.stderr
    assert not (tmp_path / "project" / ".venv").exists(), "nothing is created before the check"


def test_setup_passes_the_disk_check_with_enough_space(tmp_path):
    res = _run_setup(tmp_path, free_mb=50_000)
    assert "MB free" not in res.stderr
    assert res.returncode == 1
    assert "no Python >= 3.12 found" in res.stderr  # it went on, to look for an interpreter


def test_setup_disk_check_can_be_skipped(tmp_path):
    res = _run_setup(tmp_path, free_mb=287, LEROBOT_TRANSPORTER_SKIP_DISK_CHECK="1")
    assert "MB free" not in res.stderr
    assert "no Python >= 3.12 found" in res.stderr
