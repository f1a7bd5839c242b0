"""``vtdata import-rig``: ROS 2 MCAP recordings of a real rig -> a LeRobot dataset, through a mapping file."""

from __future__ import annotations

import argparse
from pathlib import Path

from vtdata.cli.options import add_exist_options, exist_mode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Convert ROS 2 MCAP recordings (sensor_msgs/Image, CompressedImage, JointState, "
        "geometry_msgs/PoseStamped) of a Franka + Allegro + Digit 360 rig into a LeRobot dataset; the JSON mapping "
        "names the topics (see vtdata/rig.py and docs/rig_mapping.example.json)."
    )
    parser.add_argument("files", type=Path, nargs="+", help="FILE.mcap ... (one episode each)")
    parser.add_argument("--mapping", type=Path, required=True, help="JSON topic mapping")
    parser.add_argument("--out", type=Path, required=True, help="dataset folder")
    parser.add_argument("--codec", default="h264", help="video codec: h264 (default) or libsvtav1")
    add_exist_options(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.ingest.rig import RigMapping, import_rig

    exist = exist_mode(args)
    infos = import_rig(args.files, RigMapping.load(args.mapping), args.out, exist=exist, codec=args.codec)
    print(f"Imported {len(infos)} episode(s) into {args.out}")
    return 0
