"""Real-time factor of recording: simulated seconds recorded per wall second, one process.

Usage: python bench/record.py [--task push] [--episodes 2] [--out DIR]
Prints the split (physics, IK, render, tactile, encoding) and, as its last line, one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("SVT_LOG", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from teleop import demos
from teleop.env import SimEnv
from vtdata.collect import episode_seed, make_recorder, run_episode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="push")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--codec", default="h264", help="h264 (vtdata default) or libsvtav1 (LeRobot default)")
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp(prefix="vtdata-bench-")) / "ds"
    t_setup = time.perf_counter()
    env = SimEnv(args.task)
    recorder = make_recorder(env, out, "error", args.codec)  # imports LeRobot (and torch)
    setup = time.perf_counter() - t_setup
    sim_seconds = 0.0
    encode = 0.0
    buffer = 0.0
    t_start = time.perf_counter()
    for i in range(args.episodes):
        seed = episode_seed(0, i)
        demo = demos.load(args.task, "success", env.config.ctrl_dt, seed=seed)
        t0 = time.perf_counter()
        last = run_episode(env, demo, seed, 10_000, recorder)
        t1 = time.perf_counter()
        recorder.save_episode(seed, args.task, "success", last.success)
        encode += time.perf_counter() - t1
        sim_seconds += last.time
        buffer += t1 - t0
    wall = time.perf_counter() - t_start
    t = dict(env.timings)
    sim_parts = t.get("physics", 0) + t.get("ik", 0) + t.get("render", 0) + t.get("tactile", 0)
    figures = {
        "task": args.task,
        "codec": args.codec,
        "episodes": args.episodes,
        "sim_seconds": round(sim_seconds, 2),
        "wall_seconds": round(wall, 2),
        "real_time_factor": round(sim_seconds / wall, 3),
        "startup_s": round(setup, 2),
        "sim_only_real_time_factor": round(sim_seconds / sim_parts, 3),
        "split_s": {
            "physics": round(t.get("physics", 0), 3),
            "ik": round(t.get("ik", 0), 3),
            "render": round(t.get("render", 0), 3),
            "tactile": round(t.get("tactile", 0), 3),
            "frame_buffering": round(buffer - sim_parts, 3),
            "encoding_and_save": round(encode, 3),
        },
    }
    for key, value in figures["split_s"].items():
        print(f"{key:>18}: {value:7.3f} s  ({100 * value / wall:5.1f} %)")
    print(
        f"real-time factor: {figures['real_time_factor']:.3f}x (sim only {figures['sim_only_real_time_factor']:.2f}x)"
    )
    shutil.rmtree(out.parent, ignore_errors=True)
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
