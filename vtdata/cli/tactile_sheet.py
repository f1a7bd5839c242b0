"""``vtdata tactile-sheet``: render the tactile sensor's response to standard indenters."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Press a 5 mm sphere, an edge, a corner and a flat face into each fingertip at 0.05, 0.2, 1 and 4 N "
        "and save the tactile images as one PNG."
    )
    parser.add_argument("--out", type=Path, default=Path("tactile_sheet.png"), help="PNG file to write")
    parser.add_argument("--finger", action="append", help="finger(s) to show (default: all four)")
    parser.add_argument("--no-noise", action="store_true", help="switch the sensor noise off")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import cv2

    from teleop.errors import InvalidName
    from teleop.robot import FINGERS
    from teleop.tactile import TactileConfig
    from teleop.tactile.sheet import contact_sheet
    from vtdata.errors import VtdataError

    fingers = tuple(args.finger) if args.finger else FINGERS
    for finger in fingers:
        if finger not in FINGERS:
            raise InvalidName("finger", finger, FINGERS)
    if args.out.suffix.lower() != ".png":
        raise VtdataError(f"--out must name a .png file, got {args.out}")
    sheet = contact_sheet(TactileConfig(noise_std=0.0) if args.no_noise else TactileConfig(), fingers)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), sheet[..., ::-1])
    print(f"Wrote {args.out} ({sheet.shape[1]}x{sheet.shape[0]} px: fingers {', '.join(fingers)})")
    return 0
