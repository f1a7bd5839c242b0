"""``vtdata view``: browse episodes in Rerun (camera, four tactile streams, 3D robot and forces, series)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Show dataset episodes in Rerun: spawns the viewer by default, writes .rrd with --save, "
        "serves the web viewer with --web, or streams to a running viewer with --connect."
    )
    parser.add_argument("dataset", type=Path, help="dataset folder, or one raw log FILE.mcap")
    parser.add_argument("--episode", type=int, action="append", help="episode index (repeatable; default 0)")
    sink = parser.add_mutually_exclusive_group()
    sink.add_argument("--save", type=Path, help="write FILE.rrd instead of showing")
    sink.add_argument("--web", action="store_true", help="serve the web viewer")
    sink.add_argument(
        "--connect", metavar="ADDR", help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy"
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.errors import VtdataError
    from vtdata.view import view_episodes

    if args.save is not None and args.save.suffix != ".rrd":
        raise VtdataError(f"--save must name a .rrd file, got {args.save}")
    episodes = args.episode or [0]
    written = view_episodes(args.dataset, episodes, save=args.save, web=args.web, connect=args.connect)
    for path in written:
        print(f"Wrote {path}  (open it with: rerun {path})")
    if args.web:
        import time

        print("Serving the Rerun web viewer (open the URL logged above); Ctrl-C stops it.")
        while True:
            time.sleep(1.0)
    return 0
