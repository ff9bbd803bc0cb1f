"""The teleoperation web server (aiohttp): one page, a small JSON API, one ``TeleopSession``.

Routes
------
==========================  ==================================================================
``GET  /``                  the page (``static/index.html``)
``GET  /static/<name>``     the page's own files; only names present in ``static/`` at start
``GET  /api/state``         the session state (JSON, see ``TeleopSession.state``)
``GET  /api/image/color.png``   current top-down colour map (PNG, 160 x 320)
``GET  /api/image/height.png``  current height map, colour-mapped (PNG)
``POST /api/pick``          ``{"episode", "row", "col"}``: choose the pick pixel / push start
``POST /api/cancel``        ``{"episode"}``: drop the held pick
``POST /api/place``         ``{"episode", "row", "col", "yaw_deg"}``: place / push end -> one env step
``POST /api/undo``          ``{"episode"}``: drop the last step (reset + replay)
``POST /api/discard``       ``{"episode"}``: drop the open episode, start the next
``POST /api/save``          ``{"episode"}``: commit the open episode to the dataset
``POST /api/next``          ``{"episode"}``: start the next episode
``GET  /api/oracle``        only with ``oracle_hints=True`` (tests, demos): the scripted
                            oracle's next action as pixels and yaw
==========================  ==================================================================

Every answer of ``/api/*`` is JSON ``{"ok": bool, "state": {...}, "error": str, "code": str}``;
a refused request (bad input, wrong state, stale episode after a server restart) answers 4xx
with the message to show and the current state, and changes nothing.

Safety: no request names a file or a directory. The dataset root is fixed when the server
starts; static files are served from a whitelist of names read at start. POSTs must be JSON
(``Content-Type: application/json``, so a foreign web page cannot send them without a CORS
preflight, which this server never grants), and the ``Host`` header must name the address
the server listens on (DNS-rebinding guard). The server binds 127.0.0.1 unless told otherwise.

All simulator work runs on one worker thread, one request at a time.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from aiohttp import web

from .session import TeleopError, TeleopSession

logger = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).parent / "static"
_CONTENT_TYPES = {".html": "text/html", ".js": "text/javascript", ".css": "text/css", ".png": "image/png"}
SESSION_KEY = web.AppKey("session", TeleopSession)
STATE_KEY = web.AppKey("server_state", dict)


def _png(rgb) -> bytes:
    import cv2
    import numpy as np

    ok, buf = cv2.imencode(".png", np.ascontiguousarray(np.asarray(rgb)[..., ::-1]))
    if not ok:  # pragma: no cover - cv2 always encodes uint8 RGB
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def _json(data: dict, status: int = 200) -> web.Response:
    return web.Response(
        text=json.dumps(data), status=status, content_type="application/json",
        headers={"Cache-Control": "no-store"},
    )


def _static_files() -> dict[str, Path]:
    return {p.name: p for p in STATIC_DIR.iterdir() if p.is_file() and p.suffix in _CONTENT_TYPES}


@web.middleware
async def _guard(request: web.Request, handler):
    st = request.app[STATE_KEY]
    allowed = st.get("allowed_hosts")
    if allowed is not None and request.host not in allowed:
        return _json({"ok": False, "error": f"unexpected Host header {request.host!r}", "code": "bad_host"}, 421)
    if request.method == "POST" and request.content_type != "application/json":
        return _json({"ok": False, "error": "POST bodies must be application/json", "code": "bad_input"}, 415)
    return await handler(request)


async def _run(request: web.Request, fn, *args):
    """Run ``fn`` on the simulator thread, one at a time."""
    st = request.app[STATE_KEY]
    async with st["lock"]:
        return await asyncio.get_running_loop().run_in_executor(st["executor"], fn, *args)


def _session(request: web.Request) -> TeleopSession:
    return request.app[SESSION_KEY]


async def index(request: web.Request) -> web.StreamResponse:
    return web.FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-store"})


async def static(request: web.Request) -> web.StreamResponse:
    name = request.match_info["name"]
    path = request.app[STATE_KEY]["static"].get(name)
    if path is None:
        raise web.HTTPNotFound(text="not found")
    return web.Response(body=path.read_bytes(), content_type=_CONTENT_TYPES[path.suffix],
                        headers={"Cache-Control": "no-store"})


async def state(request: web.Request) -> web.Response:
    s = _session(request)
    return _json({"ok": True, "state": await _run(request, s.state)})


async def image(request: web.Request) -> web.Response:
    s = _session(request)
    kind = request.match_info["kind"]
    if kind not in ("color", "height"):
        raise web.HTTPNotFound(text="not found")
    body = await _run(request, lambda: _png(s.image(kind)))
    return web.Response(body=body, content_type="image/png", headers={"Cache-Control": "no-store"})


def _op(name: str):
    async def handler(request: web.Request) -> web.Response:
        s = _session(request)
        try:
            body = await request.json()
        except (json.JSONDecodeError, UnicodeDecodeError, ValueError):
            return _json({"ok": False, "error": "the request body is not valid JSON", "code": "bad_input",
                          "state": await _run(request, s.state)}, 400)
        if not isinstance(body, dict):
            body = {}

        def work():
            try:
                s.check_episode(body.get("episode"))
                if name == "pick":
                    result = s.pick(body.get("row"), body.get("col"))
                elif name == "place":
                    result = s.place(body.get("row"), body.get("col"), body.get("yaw_deg", 0.0))
                elif name == "cancel":
                    result = s.cancel_pick()
                elif name == "undo":
                    result = s.undo()
                elif name == "discard":
                    result = s.discard()
                elif name == "save":
                    result = s.save()
                elif name == "next":
                    result = s.next_episode()
                else:  # pragma: no cover
                    raise TeleopError(f"unknown operation {name}", 404)
            except TeleopError as exc:
                return exc.status, {"ok": False, "error": exc.message, "code": exc.code, "state": s.state()}
            except Exception as exc:  # noqa: BLE001 - keep the page usable, say what happened
                logger.exception("teleop %s failed", name)
                return 500, {"ok": False, "error": f"{name} failed on the server: {type(exc).__name__}: {exc}",
                             "code": "server_error", "state": s.state()}
            return 200, {"ok": True, "result": result, "state": s.state()}

        status, data = await _run(request, work)
        return _json(data, status)

    return handler


async def oracle(request: web.Request) -> web.Response:
    s = _session(request)

    def work():
        from ..geometry import xyz_to_pix, yaw_from_quat
        from ..schema import decode_action

        if s.phase not in ("ready", "holding"):
            return None
        action = s.env.unwrapped.oracle_action()
        if action is None:
            return None
        pick, place = decode_action(action)
        return {
            "pick": list(xyz_to_pix(pick.position)),
            "place": list(xyz_to_pix(place.position)),
            "yaw_deg": math.degrees(yaw_from_quat(place.quaternion) - yaw_from_quat(pick.quaternion)),
        }

    return _json({"ok": True, "oracle": await _run(request, work)})


def make_app(session: TeleopSession, *, allowed_hosts: set[str] | None = None, oracle_hints: bool = False,
             close_session: bool = True) -> web.Application:
    """The aiohttp application around ``session``.

    ``allowed_hosts``: accepted ``Host`` header values (``None`` = any; ``serve`` sets the
    listening address). ``oracle_hints`` adds ``GET /api/oracle``. ``close_session``: close
    the session (env, writer; the open episode is dropped) when the app shuts down.
    """
    app = web.Application(middlewares=[_guard], client_max_size=64 * 1024)
    app[SESSION_KEY] = session
    executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="ravens-sim")
    app[STATE_KEY] = {"lock": asyncio.Lock(), "executor": executor, "static": _static_files(),
                      "allowed_hosts": allowed_hosts}
    app.router.add_get("/", index)
    app.router.add_get("/static/{name}", static)
    app.router.add_get("/api/state", state)
    app.router.add_get("/api/image/{kind}.png", image)
    for name in ("pick", "place", "cancel", "undo", "discard", "save", "next"):
        app.router.add_post(f"/api/{name}", _op(name))
    if oracle_hints:
        app.router.add_get("/api/oracle", oracle)

    async def _cleanup(app_):
        if close_session:
            await asyncio.get_running_loop().run_in_executor(executor, session.close)
        executor.shutdown(wait=True)

    app.on_cleanup.append(_cleanup)
    return app


def allowed_hosts_for(host: str, port: int) -> set[str]:
    hosts = {f"{host}:{port}"}
    if host in ("127.0.0.1", "localhost", "::1"):
        hosts |= {f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}"}
    if host in ("0.0.0.0", "::"):
        return None  # any interface: the operator chose to expose it
    return hosts


async def serve(session: TeleopSession, host: str = "127.0.0.1", port: int = 8765, oracle_hints: bool = False,
                on_ready=None) -> None:
    """Run the server until cancelled. ``port=0`` picks a free port; ``on_ready(url)`` is called
    once it listens."""
    app = make_app(session, oracle_hints=oracle_hints)
    runner = web.AppRunner(app, access_log=None)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    await site.start()
    real_port = site._server.sockets[0].getsockname()[1]
    app[STATE_KEY]["allowed_hosts"] = allowed_hosts_for(host, real_port)
    url = f"http://{'127.0.0.1' if host in ('0.0.0.0', '::') else host}:{real_port}/"
    if on_ready is not None:
        on_ready(url)
    try:
        await asyncio.Event().wait()
    finally:
        await runner.cleanup()


__all__ = ["make_app", "serve", "allowed_hosts_for", "STATIC_DIR"]
