"""Cost of writing one episode (``Recorder.save_episode``): LeRobot's statistics and embedding pass, and vtdata's.

Usage: python bench/save_episode.py [--task push] [--repeats 3]

Simulates one success-mode episode of the task with the full sensor suite, keeps its frames, and saves
the same frames into fresh datasets, alternating two ways: ``lerobot`` (LeRobot's
``RunningQuantileStats`` for the video streams' image statistics and its ``embed_images`` pass over the
episode table) and ``vtdata`` (``ImageQuantileStats`` and the pass skipped when no feature is an image,
``vtdata.dataset.encoding``). Everything else (x264, Parquet, metadata, finalize) is the same. Prints the
best and median time of each with the ratio, checks that both wrote the same per-episode statistics, and,
as its last line, one JSON object with the figures.
"""

from __future__ import annotations

import argparse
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
from vtdata.dataset import encoding
from vtdata.dataset.recorder import Recorder


def lerobots_way(on: bool) -> None:
    """Switch the recorder's encoder to LeRobot's statistics and embedding pass (or back)."""
    encoding.ImageQuantileStats = RunningQuantileStats if on else ORIGINAL_STATS
    encoding.VtdataLeRobotDataset.save_episode = LeRobotDataset.save_episode if on else ORIGINAL_SAVE


ORIGINAL_STATS = encoding.ImageQuantileStats
ORIGINAL_SAVE = encoding.VtdataLeRobotDataset.save_episode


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

    times: dict[str, list[float]] = {"lerobot": [], "vtdata": []}
    roots: dict[str, Path] = {}
    for repeat in range(args.repeats):
        for way in times:
            lerobots_way(way == "lerobot")
            root = scratch / f"{way}{repeat}"
            with Recorder(root, spec) as rec:
                rec._pending = list(frames)
                start = time.perf_counter()
                rec.save_episode(seed, "success", last.success)
                times[way].append(time.perf_counter() - start)
            roots[way] = root
    lerobots_way(False)

    a, b = episode_stats(roots["lerobot"]), episode_stats(roots["vtdata"])
    same = a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    figures = {
        "task": args.task,
        "frames": len(frames),
        "simulated_s": round(last.time, 2),
        **{f"{way}_best_s": round(min(t), 3) for way, t in times.items()},
        **{f"{way}_median_s": round(statistics.median(t), 3) for way, t in times.items()},
        "speedup_best": round(min(times["lerobot"]) / min(times["vtdata"]), 2),
        "same_episode_stats": same,
    }
    for way, t in times.items():
        print(f"{way:8s} save_episode best {min(t):.3f} s, median {statistics.median(t):.3f} s ({len(t)} runs)")
    print(f"ratio (best): {figures['speedup_best']}x; same per-episode statistics: {same}")
    print(json.dumps(figures))
    shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
