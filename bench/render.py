"""Time of one scene-camera frame (``SceneCamera.render``: build the scene, rasterize, read back) on a task's state.

Usage: [LP_NUM_THREADS=N] python bench/render.py [--task push] [--frames 300] [--seed 0]
Prints the milliseconds per frame of the full render, of the rasterization and read-back alone
(``mjr_render`` + ``mjr_readPixels``), of an empty scene (no geoms: the clear and the read-back), and the
number of geoms drawn, as one JSON line. Mesa's llvmpipe reads ``LP_NUM_THREADS`` when the context is made,
so compare thread counts by running the script once per value.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco
import numpy as np

from teleop.env import SimEnv


def per_frame_ms(fn: Callable[[], object], frames: int) -> float:
    for _ in range(10):  # warm-up
        fn()
    t0 = time.perf_counter()
    for _ in range(frames):
        fn()
    return 1e3 * (time.perf_counter() - t0) / frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="push")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    env = SimEnv(args.task)
    env.reset(seed=args.seed)
    camera = env.camera
    assert camera is not None
    renderer = camera.renderer
    full = per_frame_ms(lambda: camera.render(env.data, env.task.decorate_scene), args.frames)
    height, width = renderer.height, renderer.width
    pixels = np.empty((height, width, 3), np.uint8)
    rect = mujoco.MjrRect(0, 0, width, height)

    def draw() -> None:
        mujoco.mjr_render(rect, renderer.scene, renderer._mjr_context)
        mujoco.mjr_readPixels(pixels, None, rect, renderer._mjr_context)

    raster = per_frame_ms(draw, args.frames)
    geoms = renderer.scene.ngeom
    renderer.scene.ngeom = 0
    empty = per_frame_ms(draw, args.frames)
    renderer.scene.ngeom = geoms
    env.close()
    row = {"task": args.task, "size": [height, width], "geoms": geoms, "lp_num_threads": os.environ.get("LP_NUM_THREADS"),
           "render_ms": round(full, 3), "raster_and_readback_ms": round(raster, 3), "empty_scene_ms": round(empty, 3)}  # fmt: skip
    print(json.dumps(row))


if __name__ == "__main__":
    main()
