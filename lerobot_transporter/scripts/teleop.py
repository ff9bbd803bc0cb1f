"""ravens-teleop: record human demonstrations of a Ravens task from the browser.

Example::

    ravens-teleop --task block-insertion --root data/bi_teleop --operator alice
    # then open the printed address (http://127.0.0.1:8765/) in a browser

Click an object to pick it; its 64 px crop follows the cursor (mouse wheel or Q/E rotate it
by 10 degrees); click to place. Push tasks (sweeping-piles) take two clicks: push start and
end. Buttons: undo last step, discard episode, save episode, next episode.

Episodes are saved into a LeRobot v3 dataset with the same schema as ``ravens-record``'s oracle
demonstrations (``ravens/source`` = teleop, ``ravens/operator`` = --operator), into a new
dataset or appended to an existing one of the same task and settings. Each saved episode is
committed at once: a closed browser or a killed server loses at most the open episode.
Teleop seeds are 5000000 + i, disjoint from the oracle recorder's and lerobot-eval's.

The server listens on 127.0.0.1 only, unless --host names another interface.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import shlex
import signal
import sys
from pathlib import Path

from lerobot_transporter.scripts import DeprecatedAlias


def build_parser() -> argparse.ArgumentParser:
    from lerobot_transporter.envs import TASKS
    from lerobot_transporter.schema import SPLITS

    ap = argparse.ArgumentParser(prog="ravens-teleop", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", required=True, help=f"task name, one of: {', '.join(TASKS)}")
    ap.add_argument("--root", type=Path, required=True,
                    help="dataset directory (created, or appended to: also an oracle dataset of the same task and settings)")
    ap.add_argument("--repo-id", default=None, help="dataset repo id (default: local/ravens_<task>)")
    ap.add_argument("--operator", required=True, help="operator id stored with every episode")
    ap.add_argument("--host", default="127.0.0.1",
                    help="interface to listen on (default 127.0.0.1; another one only when given here)")
    ap.add_argument("--port", type=int, default=8765, help="port (default 8765; 0 = any free port)")
    ap.add_argument("--heightmap-source", choices=["cameras", "orthographic"], default="cameras",
                    help="as ravens-record: fuse the 3 RGB-D cameras (default) or one orthographic render (faster)")
    ap.add_argument("--include-cameras", action="store_true", help="as ravens-record: also store the raw camera images")
    ap.add_argument("--split", choices=SPLITS, default="train", help="env object split (stored as the episode's split)")
    ap.add_argument("--mode", dest="split", choices=SPLITS, action=DeprecatedAlias, new_flag="--split",
                    help=argparse.SUPPRESS)
    ap.add_argument("--overwrite", action="store_true", help="replace an existing dataset recorded with other settings")
    ap.add_argument("--oracle-hints", action="store_true",
                    help="serve GET /api/oracle (the scripted oracle's next action; for tests and demos)")
    return ap


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    from lerobot_transporter.datasets.writer import RecordingRefused
    from lerobot_transporter.teleop.server import serve
    from lerobot_transporter.teleop.session import TeleopSession

    repo_id = args.repo_id or f"local/ravens_{args.task.replace('-', '_')}"
    try:
        session = TeleopSession(
            args.task, args.root, repo_id, args.operator,
            heightmap_source=args.heightmap_source, include_cameras=args.include_cameras,
            split=args.split, overwrite=args.overwrite,
            command="ravens-teleop " + " ".join(shlex.quote(a) for a in argv),
        )
    except RecordingRefused as exc:
        print(f"ravens-teleop: {exc}", file=sys.stderr)
        return 2

    def ready(url: str) -> None:
        print(f"ravens-teleop: recording {args.task} into {session.root} as {session.operator!r}", flush=True)
        print(f"ravens-teleop: listening on {url} (Ctrl-C to stop; saved episodes are committed)", flush=True)

    # Ctrl-C (SIGINT) and SIGTERM both stop the server. A background job of a non-interactive
    # shell inherits SIGINT ignored, and Python then keeps it ignored: set the handlers ourselves.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        asyncio.run(serve(session, args.host, args.port, oracle_hints=args.oracle_hints, on_ready=ready))
    except KeyboardInterrupt:
        pass
    except OSError as exc:
        print(f"ravens-teleop: cannot listen on {args.host}:{args.port}: {exc}", file=sys.stderr)
        session.close()
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
