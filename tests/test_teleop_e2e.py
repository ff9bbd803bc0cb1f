"""End-to-end: record one block-insertion episode by clicking in headless Chromium (issue 8).

Needs Debian's Chromium (``apt-get install -y chromium``) and the ``playwright`` Python package
(driving that executable; ``playwright install`` is never run). Skips, saying which, when either
is missing. The clicks are the oracle's pick/place pixels, computed here from a separate env
reset with the page's seed. Set ``RAVENS_TELEOP_SCREENSHOT=path.png`` to keep the mid-episode
screenshot (``scripts/teleop_screenshot.py`` does, for ``docs/teleop.png``).
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import socket
from pathlib import Path

import pytest

from test_teleop import TASK, load, start_cli

CHROMIUM = next((p for p in (os.environ.get("RAVENS_CHROMIUM"), shutil.which("chromium"), "/usr/bin/chromium")
                 if p and Path(p).is_file()), None)
try:
    from playwright.sync_api import sync_playwright
except ImportError:  # pragma: no cover - depends on the environment
    sync_playwright = None

pytestmark = [
    pytest.mark.skipif(sync_playwright is None, reason="the playwright Python package is not installed (pip install playwright)"),
    pytest.mark.skipif(CHROMIUM is None, reason="no Chromium browser (apt-get install -y chromium); set RAVENS_CHROMIUM to its path"),
]
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
MARGIN, SCALE = 24, 2  # as static/app.js


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def oracle_pixels(seed: int):
    import gymnasium as gym

    from lerobot_transporter import schema
    from lerobot_transporter.envs import gym_id
    from lerobot_transporter.geometry import xyz_to_pix, yaw_from_quat

    env = gym.make(gym_id(TASK), heightmap_source="orthographic")
    try:
        env.reset(seed=seed)
        pick, place = schema.decode_action(env.unwrapped.oracle_action())
    finally:
        env.close()
    yaw = math.degrees(yaw_from_quat(place.quaternion) - yaw_from_quat(pick.quaternion))
    return xyz_to_pix(pick.position), xyz_to_pix(place.position), int(round(yaw / 10.0))


def test_record_one_episode_in_chromium(tmp_path):
    from lerobot_transporter.datasets import features as F

    root = tmp_path / "bi_teleop"
    port = free_port()
    server, url = start_cli(root, port=port)
    shot = tmp_path / "teleop.png"
    try:
        with sync_playwright() as pw:
            # a fresh profile (Playwright passes it as --user-data-dir)
            browser = pw.chromium.launch_persistent_context(
                str(tmp_path / "profile"), executable_path=CHROMIUM, headless=True, args=ARGS,
                viewport={"width": 860, "height": 740})
            page = browser.pages[0] if browser.pages else browser.new_page()
            page.goto(url)
            page.wait_for_function("document.body.dataset.phase === 'ready'")
            assert "insert the red L-shaped block" in page.inner_text("#goal")
            first = int(page.inner_text("#seed"))
            page.click("#discard")  # no step yet: discards at once, next seed
            page.wait_for_function(f"document.getElementById('seed').textContent === '{first + 1}'")
            seed = first + 1
            box = page.locator("#scene").bounding_box()

            def at(px):
                return box["x"] + MARGIN + px[1] * SCALE + 1, box["y"] + MARGIN + px[0] * SCALE + 1

            page.mouse.click(box["x"] + 5, box["y"] + 5)  # the grey border: outside the workspace
            page.wait_for_selector("#error:has-text('outside the workspace')")
            pick_px, place_px, turns = oracle_pixels(seed)
            page.mouse.click(*at(pick_px))
            page.wait_for_function("document.body.dataset.phase === 'holding'")
            page.mouse.click(*at(pick_px))  # the second click places: put it back where it was
            page.wait_for_function("document.body.dataset.phase === 'ready'", timeout=60000)
            assert page.inner_text("#steps").startswith("1 /")
            page.click("#undo")
            page.wait_for_function("document.getElementById('steps').textContent.startsWith('0 /')")

            page.mouse.click(*at(pick_px))
            page.wait_for_function("document.body.dataset.phase === 'holding'")
            page.mouse.move(*at(place_px), steps=5)
            key = "e" if turns > 0 else "q"
            for _ in range(abs(turns)):
                page.keyboard.press(key)
            assert int(page.inner_text("#yaw")) == 10 * turns
            page.screenshot(path=str(shot))
            page.mouse.click(*at(place_px))
            page.wait_for_function("document.body.dataset.phase === 'finished'", timeout=60000)
            assert "solved" in page.inner_text("#success")
            page.click("#save")
            page.wait_for_function("document.body.dataset.phase === 'saved'", timeout=60000)
            assert page.inner_text("#dataset") == "1"

            # a server killed mid-episode: the page says so and carries on with a new episode
            page.click("#next")
            page.wait_for_function(f"document.getElementById('seed').textContent === '{seed + 1}'")
            page.mouse.click(*at(oracle_pixels(seed + 1)[0]))
            page.wait_for_function("document.body.dataset.phase === 'holding'")
            server.send_signal(signal.SIGKILL)
            server.wait()
            page.mouse.click(*at(place_px))
            page.wait_for_selector("#error:has-text('Cannot reach the server')")
            server, _ = start_cli(root, port=port)
            page.wait_for_selector("#error:has-text('server was restarted')", timeout=60000)
            page.wait_for_function("document.body.dataset.phase === 'ready'")
            assert int(page.inner_text("#seed")) == seed + 2
            browser.close()
    finally:
        server.send_signal(signal.SIGINT)
        server.wait(timeout=60)

    target = os.environ.get("RAVENS_TELEOP_SCREENSHOT")
    if target:
        shutil.copyfile(shot, target)
    ds = load(root, "local/cli")
    assert ds.num_episodes == 1 and len(ds) == 2
    ep = ds.meta.episodes[0]
    assert (ep["ravens/source"], ep["ravens/operator"], ep["ravens/seed"]) == ("teleop", "erin", seed)
    assert ep["ravens/success"]
    assert F.normalize_features(ds.meta.features) == F.normalize_features(F.build_features(2))
    assert ds[0]["task"] == "insert the red L-shaped block into the gray L-shaped fixture"
