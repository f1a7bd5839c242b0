"""Cost of writing one episode (``Recorder.save_episode``): LeRobot's statistics and embedding pass, and vtdata's.

Usage: python bench/save_episode.py [--task push] [--repeats 3]

Simulates one success-mode episode of the task with the full sensor suite, keeps its frames, and saves
the same frames into fresh datasets, alternating two ways: ``lerobot`` (LeRobot's
``RunningQuantileStats`` for the video streams' image statistics and its ``embed_images`` pass over the
episode table) and ``vtdata`` (``ImageQuantileStats`` and the pass skipped when no feature is an image,
``vtdata.dataset.encoding``); and ``vtdata-before`` (vtdata's as of 2026-12-20: the image statistics' mean
of squares through ``np.mean``, before ``image_stats._sequential_mean_of_squares``, and the episode table
hashed, before ``encoding.unhashed_tables``). Everything else (x264,
Parquet, metadata, finalize) is the same. Prints the best and median time of each with its ratio to
``vtdata``, checks that all wrote the same per-episode statistics, and, as its last line, one JSON object
with the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import pandas as pd
from lerobot.datasets.compute_stats import RunningQuantileStats
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from teleop import demos
from teleop.env import SimEnv
from vtdata.collect.record import episode_seed, recording_spec, run_episode
from vtdata.dataset import encoding, image_stats
from vtdata.dataset.recorder import Recorder


def lerobots_way(on: bool) -> None:
    """Switch the recorder's encoder to LeRobot's statistics and embedding pass (or back)."""
    encoding.ImageQuantileStats = RunningQuantileStats if on else ORIGINAL_STATS
    encoding.VtdataLeRobotDataset.save_episode = LeRobotDataset.save_episode if on else ORIGINAL_SAVE


ORIGINAL_STATS = encoding.ImageQuantileStats
ORIGINAL_SAVE = encoding.VtdataLeRobotDataset.save_episode
ORIGINAL_SQUARES = image_stats._sequential_mean_of_squares
ORIGINAL_UNHASHED = encoding.unhashed_tables


def previous_code(on: bool) -> None:
    """Switch to the image statistics' mean of squares through ``np.mean`` over the ``(N, C)`` rows and
    to hashed episode tables (or back)."""

    def with_numpy(planes: np.ndarray) -> np.ndarray:
        return np.mean(planes.T.astype(np.float32, order="C") ** 2, axis=0)

    image_stats._sequential_mean_of_squares = with_numpy if on else ORIGINAL_SQUARES
    encoding.unhashed_tables = contextlib.nullcontext if on else ORIGINAL_UNHASHED


def episode_stats(root: Path) -> dict[str, np.ndarray]:
    episodes = pd.concat(pd.read_parquet(p) for p in sorted((root / "meta" / "episodes").rglob("*.parquet")))
    return {c: np.stack(episodes[c].to_numpy()) for c in episodes.columns if c.startswith("stats/")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="push")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    env = SimEnv(args.task)
    spec = recording_spec(env, "h264")
    scratch = Path(tempfile.mkdtemp(prefix="vtdata-bench-"))
    seed = episode_seed(0, 0)
    recorder = Recorder(scratch / "sim", spec)
    demo = demos.load(args.task, "success", env.config.ctrl_dt, seed=seed)
    last = run_episode(env, demo, seed, 10_000, recorder)
    frames = list(recorder._pending)  # the episode's frames, as the recorder buffers them
    recorder.close()
    env.close()

    times: dict[str, list[float]] = {"lerobot": [], "vtdata-before": [], "vtdata": []}
    roots: dict[str, Path] = {}
    for repeat in range(args.repeats):
        for way in times:
            lerobots_way(way == "lerobot")
            previous_code(way == "vtdata-before")
            root = scratch / f"{way}{repeat}"
            with Recorder(root, spec) as rec:
                rec._pending = list(frames)
                start = time.perf_counter()
                rec.save_episode(seed, "success", last.success)
                times[way].append(time.perf_counter() - start)
            roots[way] = root
    lerobots_way(False)
    previous_code(False)

    written = {way: episode_stats(root) for way, root in roots.items()}
    a = written["vtdata"]
    same = all(b.keys() == a.keys() and all(np.array_equal(a[k], b[k]) for k in a) for b in written.values())
    figures = {
        "task": args.task,
        "frames": len(frames),
        "simulated_s": round(last.time, 2),
        **{f"{way}_best_s": round(min(t), 3) for way, t in times.items()},
        **{f"{way}_median_s": round(statistics.median(t), 3) for way, t in times.items()},
        **{
            f"vtdata_over_{way}_best": round(min(times["vtdata"]) / min(t), 2)
            for way, t in times.items()
            if way != "vtdata"
        },
        "same_episode_stats": same,
    }
    for way, t in times.items():
        ratio = f", vtdata / {way} {min(times['vtdata']) / min(t):.2f}x" if way != "vtdata" else ""
        print(f"{way:14s} save_episode best {min(t):.3f} s, median {statistics.median(t):.3f} s ({len(t)} runs){ratio}")
    print(f"same per-episode statistics: {same}")
    print(json.dumps(figures))
    shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
