"""Image statistics of one episode's frames: vtdata's ``ImageQuantileStats`` against LeRobot's class.

Usage: python bench/image_stats.py [--frames 30] [--rounds 3]

Updates ``vtdata.dataset.image_stats.ImageQuantileStats`` and LeRobot's ``RunningQuantileStats`` with
the batches the recorder feeds them: a 192 x 320 scene frame downsampled the way LeRobot samples it
(96 x 160) and a 120 x 160 tactile frame, random pixels with a settled range (so LeRobot's re-binning
loop, which ours also beats, does not dominate), in alternating rounds in one process; also ours with
the mean of squares through ``np.mean`` (the code before the running sum). Checks that every variant
gives the same statistics and prints each one's best time per camera + tactile frame pair, the ratios,
and, as its last line, one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lerobot.datasets.compute_stats import RunningQuantileStats, auto_downsample_height_width

import vtdata.dataset.image_stats as image_stats

SEQUENTIAL = image_stats._sequential_mean_of_squares


def _numpy_mean_of_squares(planes: np.ndarray) -> np.ndarray:
    return np.mean(planes.T.astype(np.float32, order="C") ** 2, axis=0)  # the (N, C) rows, as before


def run(
    make: Callable[[], RunningQuantileStats], frames: list[np.ndarray], tactile: list[np.ndarray]
) -> tuple[float, dict]:
    start = time.perf_counter()
    camera, touch = make(), make()
    for frame in frames:
        camera.update(frame)
    for frame in tactile:
        touch.update(frame)
    return (time.perf_counter() - start) / len(frames), {
        **camera.get_statistics(),
        **{f"t_{k}": v for k, v in touch.get_statistics().items()},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    scene = [rng.integers(0, 256, (192, 320, 3), dtype=np.uint8) for _ in range(args.frames)]
    for frame in scene:
        frame[0, 0], frame[0, 2] = 0, 255  # the range settled from the first frame
    frames = [auto_downsample_height_width(f.transpose(2, 0, 1)).transpose(1, 2, 0).reshape(-1, 3) for f in scene]
    tactile = [rng.integers(0, 256, (120 * 160, 3), dtype=np.uint8) for _ in range(args.frames)]
    for frame in tactile:
        frame[0], frame[1] = 0, 255
    variants = {
        "vtdata": (image_stats.ImageQuantileStats, SEQUENTIAL),
        "vtdata, np.mean of squares": (image_stats.ImageQuantileStats, _numpy_mean_of_squares),
        "LeRobot": (RunningQuantileStats, SEQUENTIAL),
    }
    times: dict[str, list[float]] = {name: [] for name in variants}
    stats = {}
    for _ in range(args.rounds):
        for name, (make, squares) in variants.items():
            image_stats._sequential_mean_of_squares = squares
            seconds, stats[name] = run(make, frames, tactile)
            times[name].append(seconds)
    image_stats._sequential_mean_of_squares = SEQUENTIAL
    same = all(np.array_equal(s[k], stats["LeRobot"][k]) for s in stats.values() for k in stats["LeRobot"])
    best = {k: min(v) for k, v in times.items()}
    for name, seconds in best.items():
        print(f"{name:>26}: {1e3 * seconds:.2f} ms per camera + tactile frame pair (best of {args.rounds})")
    for name in list(variants)[1:]:
        print(f"vtdata / {name}: {best['vtdata'] / best[name]:.2f}x")
    print(f"same statistics: {same}")
    print(json.dumps({"ms_per_frame_pair": {k: round(1e3 * v, 3) for k, v in best.items()}, "same_statistics": same}))


if __name__ == "__main__":
    main()
