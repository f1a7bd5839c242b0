"""Image statistics of one episode's frames: the mean read off the value counts against ``np.mean``.

Usage: python bench/image_stats.py [--frames 30] [--rounds 3]

Updates ``vtdata.dataset.image_stats.ImageQuantileStats`` with random 192 x 320 camera frames and
120 x 160 tactile frames, alternating rounds with the counted mean (today's) and with ``np.mean`` (the
counted path switched off), in one process; checks that both give the same statistics and prints each
one's best time per camera + tactile frame pair, the ratio, and, as its last line, one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import vtdata.dataset.image_stats as image_stats


def run(frames: list[np.ndarray], tactile: list[np.ndarray], limit: int) -> tuple[float, dict]:
    image_stats.EXACT_SUM_PIXELS = limit
    start = time.perf_counter()
    camera, touch = image_stats.ImageQuantileStats(), image_stats.ImageQuantileStats()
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
    frames = [rng.integers(0, 256, (192 * 320, 3), dtype=np.uint8) for _ in range(args.frames)]
    tactile = [rng.integers(0, 256, (120 * 160, 3), dtype=np.uint8) for _ in range(args.frames)]
    counted_limit = image_stats.EXACT_SUM_PIXELS
    times: dict[str, list[float]] = {"counted": [], "np.mean": []}
    stats = {}
    for _ in range(args.rounds):
        for name, limit in (("counted", counted_limit), ("np.mean", 0)):
            seconds, stats[name] = run(frames, tactile, limit)
            times[name].append(seconds)
    image_stats.EXACT_SUM_PIXELS = counted_limit
    same = all(np.array_equal(stats["counted"][k], stats["np.mean"][k]) for k in stats["np.mean"])
    best = {k: min(v) for k, v in times.items()}
    for name, seconds in best.items():
        print(f"{name:>8}: {1e3 * seconds:.2f} ms per camera + tactile frame pair (best of {args.rounds})")
    print(f"counted / np.mean: {best['counted'] / best['np.mean']:.2f}x; same statistics: {same}")
    print(json.dumps({"ms_per_frame_pair": {k: round(1e3 * v, 3) for k, v in best.items()}, "same_statistics": same}))


if __name__ == "__main__":
    main()
