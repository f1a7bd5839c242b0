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
os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2

from teleop.robot import FINGERS
from teleop.tactile import TactileConfig
from teleop.tactile.indenter import IndenterBench

cv2.setNumThreads(1)


def measure(benches: list[IndenterBench], frames: int) -> tuple[float, dict[str, float]]:
    for bench in benches:
        bench.sensor.timings.clear()
    start = time.perf_counter()
    for _ in range(frames):
        for bench in benches:
            bench.sensor.render(bench.model, bench.data)
    wall = time.perf_counter() - start
    stages: dict[str, float] = {}
    for bench in benches:
        for key, value in bench.sensor.timings.items():
            stages[key] = stages.get(key, 0.0) + value
    n = frames * len(benches)
    return n / wall, {k: round(1e3 * v / n, 4) for k, v in stages.items()}


def depth_render_ms(bench: IndenterBench, size: tuple[int, int], frames: int) -> float:
    """The alternative to ray casting: an offscreen depth render from inside the pad [ms/frame]."""
    import mujoco

    renderer = mujoco.Renderer(bench.model, height=size[0], width=size[1])
    renderer.enable_depth_rendering()
    start = time.perf_counter()
    for _ in range(frames):
        renderer.update_scene(bench.data, camera="inner")
        renderer.render()
    elapsed = time.perf_counter() - start
    renderer.close()
    return 1e3 * elapsed / frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--height", type=int, default=120)
    parser.add_argument("--width", type=int, default=160)
    args = parser.parse_args()
    config = TactileConfig(height=args.height, width=args.width)
    contact = [IndenterBench("sphere", config, seed=k, finger=f) for k, f in enumerate(FINGERS)]
    for bench in contact:
        bench.press(2.0, x=0.004)
    free = [IndenterBench("sphere", config, seed=k, finger=f) for k, f in enumerate(FINGERS)]
    for bench in free:
        bench.press(0.0)
    fps_contact, split_contact = measure(contact, args.frames)
    fps_free, split_free = measure(free, args.frames)
    rows = max(2, args.height // config.ray_stride), max(2, args.width // config.ray_stride)
    depth_ms = depth_render_ms(contact[1], rows, args.frames)
    rays_ms = split_contact.get("rays", 0.0)
    print(f"resolution {args.height}x{args.width}, {len(FINGERS)} sensors, one core")
    print(
        f"in contact : {fps_contact:8.0f} sensor-frames/s  ({fps_contact / 4:6.0f} Hz for all four)  ms/frame by stage {split_contact}"
    )
    print(
        f"no contact : {fps_free:8.0f} sensor-frames/s  ({fps_free / 4:6.0f} Hz for all four)  ms/frame by stage {split_free}"
    )
    print(
        f"geometry   : rays {rays_ms:.3f} ms vs offscreen depth render {depth_ms:.3f} ms per sensor-frame "
        f"at {rows[0]}x{rows[1]} (ray casting is {depth_ms / max(rays_ms, 1e-9):.1f}x faster)"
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
                "depth_render_ms_per_frame": round(depth_ms, 4),
                "rays_ms_per_frame": rays_ms,
            }
        )
    )


if __name__ == "__main__":
    main()
