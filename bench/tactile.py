"""Tactile sensor speed: sensor-frames per second for the four fingertip sensors on one core.

Usage: python bench/tactile.py [--frames 200] [--height 120 --width 160]
Each of the four sensors (thumb, index, middle, ring pads) is pressed by a sphere (the in-contact path: rays,
indentation, shading) and, separately, left untouched (the no-contact path: background + noise). Prints the
split by stage and, as its last line, one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2

from teleop.robot import FINGERS
from teleop.tactile import TactileConfig
from teleop.tactile.rig import TactileRig

cv2.setNumThreads(1)


def measure(rigs: list[TactileRig], frames: int) -> tuple[float, dict[str, float]]:
    for rig in rigs:
        rig.sensor.timings.clear()
    start = time.perf_counter()
    for _ in range(frames):
        for rig in rigs:
            rig.sensor.render(rig.model, rig.data)
    wall = time.perf_counter() - start
    stages: dict[str, float] = {}
    for rig in rigs:
        for key, value in rig.sensor.timings.items():
            stages[key] = stages.get(key, 0.0) + value
    n = frames * len(rigs)
    return n / wall, {k: round(1e3 * v / n, 4) for k, v in stages.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--height", type=int, default=120)
    parser.add_argument("--width", type=int, default=160)
    args = parser.parse_args()
    config = TactileConfig(height=args.height, width=args.width)
    contact = [TactileRig("sphere", config, seed=k, finger=f) for k, f in enumerate(FINGERS)]
    for rig in contact:
        rig.press(2.0, x=0.004)
    free = [TactileRig("sphere", config, seed=k, finger=f) for k, f in enumerate(FINGERS)]
    for rig in free:
        rig.press(0.0)
    fps_contact, split_contact = measure(contact, args.frames)
    fps_free, split_free = measure(free, args.frames)
    print(f"resolution {args.height}x{args.width}, {len(FINGERS)} sensors, one core")
    print(
        f"in contact : {fps_contact:8.0f} sensor-frames/s  ({fps_contact / 4:6.0f} Hz for all four)  ms/frame by stage {split_contact}"
    )
    print(
        f"no contact : {fps_free:8.0f} sensor-frames/s  ({fps_free / 4:6.0f} Hz for all four)  ms/frame by stage {split_free}"
    )
    print(
        json.dumps(
            {
                "resolution": [args.height, args.width],
                "sensors": len(FINGERS),
                "contact_frames_per_s": round(fps_contact, 1),
                "no_contact_frames_per_s": round(fps_free, 1),
                "contact_ms_per_frame": split_contact,
                "no_contact_ms_per_frame": split_free,
            }
        )
    )


if __name__ == "__main__":
    main()
