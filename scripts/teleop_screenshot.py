"""Make docs/teleop.png: the teleop page mid-episode (a block picked, its crop turned over the
fixture), taken by the end-to-end browser test in headless Chromium.

    .venv/bin/python scripts/teleop_screenshot.py
"""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

if __name__ == "__main__":
    out = ROOT / "docs" / "teleop.png"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "RAVENS_TELEOP_SCREENSHOT": str(out)}
    rc = subprocess.call([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider",
                          "tests/test_teleop_e2e.py"], cwd=ROOT, env=env)
    if rc == 0 and out.is_file():
        print(f"wrote {out}")
    sys.exit(rc)
