"""Browser teleoperation (issue 8): the episode state machine, the HTTP API, path safety, the CLI.

No browser here (see test_teleop_e2e.py). Orthographic height maps for speed.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from lerobot_transporter import schema
from lerobot_transporter.datasets import features as F
from lerobot_transporter.geometry import xyz_to_pix, yaw_from_quat
from lerobot_transporter.teleop.session import TELEOP_FIRST_SEED, TeleopError, TeleopSession

TASK = "block-insertion"
FAST = dict(heightmap_source="orthographic")
ENV = {**os.environ, "HF_HUB_OFFLINE": "1"}


def oracle_clicks(session: TeleopSession) -> tuple[tuple[int, int], tuple[int, int], float]:
    """The oracle's next action as the pixels and yaw an operator would click (10 degree steps)."""
    pick, place = schema.decode_action(session.env.unwrapped.oracle_action())
    yaw = math.degrees(yaw_from_quat(place.quaternion) - yaw_from_quat(pick.quaternion))
    return xyz_to_pix(pick.position), xyz_to_pix(place.position), round(yaw / 10.0) * 10.0


def load(root: Path, repo_id: str = "local/teleop"):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(repo_id, root=root)


def color(obs) -> np.ndarray:
    return obs[schema.OBS_PIXELS][schema.OBS_COLOR]


# ----------------------------------------------------------------------------- state machine
def test_session_state_machine_undo_save(tmp_path):
    root = tmp_path / "ds"
    s = TeleopSession(TASK, root, "local/teleop", "alice", **FAST)
    try:
        st = s.state()
        assert (st["phase"], st["seed"], st["steps"], st["goal"]) == ("ready", TELEOP_FIRST_SEED, 0, s.description)
        with pytest.raises(TeleopError, match="nothing is held"):
            s.place(10, 10)
        with pytest.raises(TeleopError, match="outside the workspace") as e:
            s.pick(320, 5)
        assert e.value.status == 400
        for bad in ((float("nan"), 3), ("x", 3), (None, 3)):
            with pytest.raises(TeleopError) as e:
                s.pick(*bad)
            assert e.value.status == 400
        with pytest.raises(TeleopError, match="bare table"):
            s.pick(0, 0)
        with pytest.raises(TeleopError, match="no step to undo"):
            s.undo()
        with pytest.raises(TeleopError, match="no step yet"):
            s.save()
        assert s.phase == "ready"

        s.discard()  # seed 5000001: the oracle turns the block by ~124 degrees (sign matters)
        assert s.seed == TELEOP_FIRST_SEED + 1
        pick_px, place_px, yaw = oracle_clicks(s)
        assert 60 <= abs(yaw) <= 150, yaw
        reset_color = color(s.observation).copy()
        s.pick(*pick_px)
        assert s.phase == "holding"
        with pytest.raises(TeleopError, match="already holding"):
            s.pick(*pick_px)
        with pytest.raises(TeleopError, match="pick is held"):
            s.save()
        s.cancel_pick()
        s.pick(*pick_px)
        s.place(*place_px, -yaw)  # the wrong way round: no success
        assert s.state()["steps"] == 1 and not s.info["is_success"]
        s.undo()  # reset(seed) + replay of nothing
        assert s.phase == "ready" and not s.steps
        assert "warning" not in s.message
        np.testing.assert_array_equal(color(s.observation), reset_color)
        np.testing.assert_array_equal(color(s.env.unwrapped._last_obs), reset_color)
        s.pick(*pick_px)
        res = s.place(*place_px, yaw)
        assert res["terminated"] and s.info["is_success"], s.message
        assert s.phase == "finished"
        with pytest.raises(TeleopError, match="finished"):
            s.pick(*pick_px)
        with pytest.raises(TeleopError, match="unsaved steps"):
            s.next_episode()
        index = s.save()
        assert index == 0 and s.phase == "saved"
        for op in (s.undo, s.save, s.discard, lambda: s.pick(*pick_px)):
            with pytest.raises(TeleopError, match="saved"):
                op()
        s.next_episode()
        assert s.seed == TELEOP_FIRST_SEED + 2 and s.phase == "ready"
    finally:
        s.close()

    ds = load(root)
    assert ds.num_episodes == 1 and len(ds) == 2
    ep = ds.meta.episodes[0]
    assert ep["ravens/source"] == "teleop" and ep["ravens/operator"] == "alice"
    assert ep["ravens/seed"] == TELEOP_FIRST_SEED + 1 and ep["ravens/success"]
    assert F.normalize_features(ds.meta.features) == F.normalize_features(F.build_features(s.max_objects))
    a = ds[0]["action"].numpy()
    assert np.allclose(a[schema.PICK_QUAT], [0, 0, 0, 1])
    assert math.isclose(math.degrees(yaw_from_quat(a[schema.PLACE_QUAT])), yaw, abs_tol=1e-3)
    assert ds[1]["next.done"].item() and ds[1]["next.success"].item()


def test_undo_replays_deterministically(tmp_path):
    """Undo of the second step rebuilds the state after the first by reset + replay."""
    s = TeleopSession(TASK, tmp_path / "ds", "local/teleop", "alice", **FAST)
    try:
        pick_px, place_px, yaw = oracle_clicks(s)
        s.pick(*pick_px)
        s.place(*pick_px, 30.0)  # put it down where it was, turned: keeps the episode open
        assert s.phase == "ready", s.message
        after_first = color(s.observation).copy()
        p2, q2, y2 = oracle_clicks(s)
        s.pick(*p2)
        s.place(*q2, y2)
        s.undo()
        assert len(s.steps) == 1 and "warning" not in s.message
        np.testing.assert_array_equal(color(s.env.unwrapped._last_obs), after_first)
    finally:
        s.close()


def test_push_task_takes_start_and_end(tmp_path):
    s = TeleopSession("sweeping-piles", tmp_path / "ds", "local/sweep", "bob", **FAST)
    try:
        assert s.primitive == "push"
        s.pick(100, 40)  # the table is a valid push start
        with pytest.raises(TeleopError, match="end is the start"):
            s.place(100, 40)
        a = s.action_for((100, 40), (150, 80), 90.0)
        assert np.allclose(a[schema.PICK_QUAT], [0, 0, 0, 1]) and np.allclose(a[schema.PLACE_QUAT], [0, 0, 0, 1])
        assert a[schema.PLACE_POS][2] == a[schema.PICK_POS][2]
        s.place(150, 80)
        assert len(s.steps) == 1 and s.phase == "ready"
    finally:
        s.close()


def test_appends_to_oracle_dataset_and_resumes_seeds(tmp_path):
    from lerobot_transporter.datasets.recorder import record
    from lerobot_transporter.datasets.writer import RecordingRefused, read_manifest

    root = tmp_path / "bi"
    record(TASK, 1, root, "local/bi", heightmap_source="orthographic", progress=False, commit_every=1)
    before = read_manifest(root)
    with pytest.raises(RecordingRefused, match="heightmap_source"):
        TeleopSession(TASK, root, "local/bi", "alice", heightmap_source="cameras")
    with pytest.raises(RecordingRefused, match="task"):
        TeleopSession("block-insertion-translation", root, "local/bi", "alice", **FAST)

    s = TeleopSession(TASK, root, "local/bi", "alice", **FAST)
    try:
        assert s.seed == TELEOP_FIRST_SEED
        pick_px, place_px, yaw = oracle_clicks(s)
        s.pick(*pick_px)
        s.place(*place_px, yaw)
        s.save()
        s.next_episode()  # an open episode that a "killed server" loses
    finally:
        s.close()
    after = read_manifest(root)
    assert after["identity"] == before["identity"]  # still appendable by ravens-record
    assert after["progress"]["next_seed_index"] == before["progress"]["next_seed_index"]
    assert after["progress"]["teleop_next_seed_index"] == 2

    ds = load(root, "local/bi")
    assert ds.num_episodes == 2
    assert list(ds.meta.episodes["ravens/source"]) == ["oracle", "teleop"]
    assert list(ds.meta.episodes["ravens/operator"]) == ["", "alice"]

    s2 = TeleopSession(TASK, root, "local/bi", "carol", **FAST)  # "restarted server"
    try:
        assert s2.seed == TELEOP_FIRST_SEED + 2  # the lost episode's seed is not reused
        with pytest.raises(TeleopError, match="restarted") as e:
            s2.check_episode(s.episode_id)
        assert e.value.code == "stale"
    finally:
        s2.close()


def test_oracle_recorder_appends_to_teleop_dataset(tmp_path):
    """The reverse direction: ravens-record tops up a dataset that teleop created, keeps the
    teleop seed counter, resumes with its own settings and refuses other frame settings."""
    from lerobot_transporter.datasets.recorder import record
    from lerobot_transporter.datasets.writer import RecordingRefused, read_manifest

    root = tmp_path / "bi"
    s = TeleopSession(TASK, root, "local/bi", "alice", **FAST)
    try:
        pick_px, place_px, yaw = oracle_clicks(s)
        s.pick(*pick_px)
        s.place(*place_px, yaw)
        s.save()
    finally:
        s.close()
    with pytest.raises(RecordingRefused, match="heightmap_source"):
        record(TASK, 1, root, "local/bi", heightmap_source="cameras", progress=False)
    r = record(TASK, 1, root, "local/bi", heightmap_source="orthographic", progress=False, commit_every=1)
    assert (r.episodes, r.added) == (2, 1)
    m = read_manifest(root)
    assert m["identity"]["source"] == "teleop"  # the dataset's own identity is unchanged
    assert m["source_identity"]["oracle"]["seed_split"] == "train"
    assert m["progress"]["teleop_next_seed_index"] == 1 and m["progress"]["next_seed_index"] >= 1
    # resume: a second oracle episode; different oracle settings on resume are refused
    record(TASK, 2, root, "local/bi", heightmap_source="orthographic", progress=False, commit_every=1)
    with pytest.raises(RecordingRefused, match="keep_failures"):
        record(TASK, 3, root, "local/bi", heightmap_source="orthographic", progress=False, keep_failures=True)
    ds = load(root, "local/bi")
    assert list(ds.meta.episodes["ravens/source"]) == ["teleop", "oracle", "oracle"]
    seeds = list(ds.meta.episodes["ravens/seed"])
    assert seeds[0] == TELEOP_FIRST_SEED and len(set(seeds)) == 3
    s2 = TeleopSession(TASK, root, "local/bi", "bob", **FAST)  # teleop still appends, next seed
    try:
        assert s2.seed == TELEOP_FIRST_SEED + 1
    finally:
        s2.close()


# ----------------------------------------------------------------------------- HTTP API
def _files(area: Path) -> set[str]:
    return {p.relative_to(area).as_posix() for p in area.rglob("*") if p.is_file()}


def test_http_api_and_path_safety(tmp_path):
    from aiohttp.test_utils import TestClient, TestServer

    from lerobot_transporter.teleop.server import make_app

    area = tmp_path / "area"
    (area / "outside").mkdir(parents=True)
    (area / "outside" / "secret.txt").write_text("secret")
    root = area / "ds"
    s = TeleopSession(TASK, root, "local/teleop", "dora", **FAST)
    before_outside = {f for f in _files(area) if not f.startswith("ds/")}

    async def run():
        app = make_app(s, oracle_hints=True, allowed_hosts=None, close_session=False)
        async with TestClient(TestServer(app, host="127.0.0.1")) as c:
            r = await c.get("/")
            assert r.status == 200 and "<canvas" in await r.text()
            r = await c.get("/static/app.js")
            assert r.status == 200 and "text/javascript" in r.headers["Content-Type"]
            for bad in ("/static/../session.py", "/static/%2e%2e%2fsession.py", "/static/..%2Fserver.py",
                        "/static/%2e%2e/%2e%2e/outside/secret.txt", "/static/nope.js", "/static/",
                        "/api/image/..%2F..%2Foutside%2Fsecret.txt.png", "/api/image/secret.png",
                        "/../outside/secret.txt", "/ds/meta/info.json", "/api/state/../../outside/secret.txt"):
                r = await c.get(bad)
                body = await r.read()
                assert r.status == 404, (bad, r.status)
                assert b"secret" not in body and b"import" not in body, bad

            r = await c.get("/api/state")
            st = (await r.json())["state"]
            assert st["phase"] == "ready" and st["task"] == TASK and st["operator"] == "dora"
            r = await c.get("/api/image/color.png")
            assert r.status == 200 and r.headers["Content-Type"] == "image/png"
            import cv2

            img = cv2.imdecode(np.frombuffer(await r.read(), np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
            np.testing.assert_array_equal(img, color(s.observation))
            r = await c.get("/api/image/height.png")
            assert r.status == 200

            # bad requests: never a changed state
            r = await c.post("/api/pick", data="row=1", headers={"Content-Type": "text/plain"})
            assert r.status == 415
            r = await c.post("/api/pick", data="{not json", headers={"Content-Type": "application/json"})
            assert r.status == 400 and (await r.json())["state"]["phase"] == "ready"
            r = await c.post("/api/pick", json={"episode": st["episode"], "row": -1, "col": 5})
            d = await r.json()
            assert r.status == 400 and d["code"] == "outside" and "outside the workspace" in d["error"]
            r = await c.post("/api/place", json={"episode": st["episode"], "row": 10, "col": 5})
            assert r.status == 409 and (await r.json())["state"]["phase"] == "ready"
            r = await c.post("/api/pick", json={"episode": "deadbeef-1", "row": 10, "col": 5})
            d = await r.json()
            assert r.status == 409 and d["code"] == "stale" and "restarted" in d["error"]

            hint = (await (await c.get("/api/oracle")).json())["oracle"]
            ep = st["episode"]
            r = await c.post("/api/pick", json={"episode": ep, "row": hint["pick"][0], "col": hint["pick"][1]})
            assert r.status == 200 and (await r.json())["state"]["holding"] == hint["pick"]
            r = await c.post("/api/pick", json={"episode": ep, "row": hint["pick"][0], "col": hint["pick"][1]})
            assert r.status == 409 and "already holding" in (await r.json())["error"]
            yaw = round(hint["yaw_deg"] / 10) * 10
            r = await c.post("/api/place", json={"episode": ep, "row": hint["place"][0], "col": hint["place"][1], "yaw_deg": yaw})
            d = await r.json()
            assert r.status == 200 and d["state"]["success"] and d["state"]["phase"] == "finished", d
            r = await c.post("/api/save", json={"episode": ep})
            d = await r.json()
            assert r.status == 200 and d["state"]["phase"] == "saved" and d["state"]["dataset_episodes"] == 1
            r = await c.post("/api/next", json={"episode": ep})
            d = await r.json()
            assert r.status == 200 and d["state"]["seed"] == TELEOP_FIRST_SEED + 1
            r = await c.post("/api/undo", json={"episode": ep})  # the saved episode's id: stale
            assert r.status == 409 and (await r.json())["code"] == "stale"

        # the Host guard (DNS rebinding): only the listening address is accepted
        app2 = make_app(s, allowed_hosts={"127.0.0.1:1"}, close_session=False)
        async with TestClient(TestServer(app2, host="127.0.0.1")) as c:
            r = await c.get("/api/state")
            assert r.status == 421

    try:
        asyncio.run(run())
    finally:
        s.close()
    after = _files(area)
    assert {f for f in after if not f.startswith("ds/")} == before_outside  # nothing written outside the root
    assert (area / "outside" / "secret.txt").read_text() == "secret"
    assert load(root).num_episodes == 1


def test_allowed_hosts():
    from lerobot_transporter.teleop.server import allowed_hosts_for

    assert allowed_hosts_for("127.0.0.1", 8765) == {"127.0.0.1:8765", "localhost:8765", "[::1]:8765"}
    assert allowed_hosts_for("0.0.0.0", 8765) is None
    assert allowed_hosts_for("192.168.1.5", 80) == {"192.168.1.5:80"}


# ----------------------------------------------------------------------------- CLI + kill -9
def start_cli(root: Path, *extra: str, port: int = 0, sigint_ignored: bool = False) -> tuple[subprocess.Popen, str]:
    """Start ravens-teleop; ``sigint_ignored`` starts it the way a background job of a
    non-interactive shell does, with SIGINT ignored."""
    cmd = [sys.executable, "-m", "lerobot_transporter.scripts.teleop", "--task", TASK, "--root", str(root),
           "--operator", "erin", "--repo-id", "local/cli", "--heightmap-source", "orthographic",
           "--port", str(port), *extra]
    pre = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if sigint_ignored else None
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=ENV,
                         preexec_fn=pre)
    deadline = time.time() + 300  # server start-up took 190-236 s on a loaded 2-core machine
    for line in p.stdout:
        m = re.search(r"listening on (http://\S+/)", line)
        if m:
            return p, m.group(1)
        if time.time() > deadline:
            break
    p.kill()
    raise AssertionError("ravens-teleop did not start")


def http(url: str, body: dict | None = None) -> tuple[int, dict]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        raw = e.read()
        try:
            return e.code, json.loads(raw)
        except json.JSONDecodeError:
            return e.code, {"error": raw.decode(errors="replace")}


def test_cli_records_and_kill9_loses_only_the_open_episode(tmp_path):
    root = tmp_path / "ds"
    p, url = start_cli(root, "--oracle-hints")
    try:
        assert url.startswith("http://127.0.0.1:")  # loopback by default
        _, d = http(url + "api/state")
        ep = d["state"]["episode"]
        _, h = http(url + "api/oracle")
        h = h["oracle"]
        assert http(url + "api/pick", {"episode": ep, "row": h["pick"][0], "col": h["pick"][1]})[0] == 200
        code, d = http(url + "api/place", {"episode": ep, "row": h["place"][0], "col": h["place"][1],
                                           "yaw_deg": round(h["yaw_deg"] / 10) * 10})
        assert code == 200 and d["state"]["success"], d
        assert http(url + "api/save", {"episode": ep})[0] == 200
        code, d = http(url + "api/next", {"episode": ep})
        ep2 = d["state"]["episode"]
        _, h = http(url + "api/oracle")
        h = h["oracle"]
        http(url + "api/pick", {"episode": ep2, "row": h["pick"][0], "col": h["pick"][1]})
        code, d = http(url + "api/place", {"episode": ep2, "row": h["place"][0], "col": 150, "yaw_deg": 0})
        assert code == 200 and d["state"]["steps"] == 1  # an open episode with a step
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    assert load(root, "local/cli").num_episodes == 1  # the saved episode survives kill -9

    # Ctrl-C stops it even when it was started with SIGINT ignored (a background job)
    p, url = start_cli(root, sigint_ignored=True)
    try:
        _, d = http(url + "api/state")
        assert d["state"]["seed"] == TELEOP_FIRST_SEED + 2 and d["state"]["dataset_episodes"] == 1
        code, d = http(url + "api/pick", {"episode": ep2, "row": 100, "col": 50})
        assert code == 409 and "restarted" in d["error"]
        assert http(url + "api/oracle")[0] == 404  # hints only when asked for
    finally:
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=60) == 0
    # and SIGTERM (docker stop, systemd, kill) stops it cleanly too
    p, url = start_cli(root)
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=60) == 0
    assert load(root, "local/cli").num_episodes == 1


def test_cli_help():
    from lerobot_transporter.scripts.teleop import build_parser

    text = build_parser().format_help()
    for opt in ("--task", "--root", "--repo-id", "--operator", "--host", "--port"):
        assert opt in text
    assert build_parser().parse_args(["--task", TASK, "--root", "r", "--operator", "o"]).host == "127.0.0.1"
