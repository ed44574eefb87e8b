"""``hpr show``: open a grasp's rerun recording in the viewer.

A thin layer over :func:`hpr.recording_files.show_recording`.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "show",
        help="open a grasp's rerun recording (hpr run --record) in rerun's viewer",
        description="Open RUN_DIR/GRASP/recording.rrd (or any .rrd) in rerun's native viewer, or serve it "
        "on localhost with rerun's web viewer (--web).",
    )
    p.add_argument("path", type=Path, metavar="RUN_DIR/GRASP", help="a grasp folder of a run, or an .rrd file")
    p.add_argument("--web", action="store_true", help="serve the web viewer on http://127.0.0.1:PORT instead")
    p.add_argument("--port", type=int, default=9090, help="web viewer port (default 9090)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from hpr.recording_files import show_recording

    return show_recording(args.path, web=args.web, port=args.port)
