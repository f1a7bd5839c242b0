"""Cost of opening a write session (``LeRobotDataset.resume``) as a dataset grows, LeRobot's way and vtdata's.

Usage: python bench/write_session.py [--episodes 10 25 50 100]

The recorder opens one write session per episode. LeRobot's ``resume`` reads the whole episodes table
through Hugging Face ``datasets``; ``vtdata.dataset.write_session.resume`` reads its last row. The bench
records short episodes (3 frames, small cameras, so the dataset grows quickly) and, at each size, times
both ways of opening a session on the same folder right after an episode was saved, as the recorder opens
them (LeRobot's first open after a save converts the changed table again; later ones hit the ``datasets``
cache, also shown), with the ratio. The last line is one
JSON object with the figures.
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
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lerobot.datasets.lerobot_dataset import LeRobotDataset

from teleop.env import EnvConfig, SimEnv
from vtdata.collect.record import frame_record, recording_spec
from vtdata.dataset import write_session
from vtdata.dataset.recorder import Recorder


def best_of(fn, repeats: int = 3) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, nargs="+", default=[10, 25, 50, 100], help="dataset sizes")
    args = parser.parse_args()
    env = SimEnv("push", EnvConfig(camera_height=32, camera_width=48))
    root = Path(tempfile.mkdtemp(prefix="vtdata-bench-")) / "ds"
    recorder = Recorder(root, recording_spec(env))
    frame = env.reset(0)
    rows = []
    try:
        for size in sorted(args.episodes):
            while recorder.num_episodes < size:
                for _ in range(3):
                    recorder.add_frame(frame_record(frame, [0, 0, 0, 1, 0, 0, 0, 0], env.task.instruction, "bench"))
                recorder.save_episode(seed=recorder.num_episodes, mode="success", success=False)
            lerobot = best_of(lambda: LeRobotDataset.resume("vtdata/bench", root=root).finalize(), repeats=1)
            cached = best_of(lambda: LeRobotDataset.resume("vtdata/bench", root=root).finalize())
            vtdata = best_of(lambda: write_session.resume(LeRobotDataset, "vtdata/bench", root).finalize())
            rows.append({"episodes": size, "lerobot_resume_s": round(lerobot, 3), "lerobot_cached_s": round(cached, 3),
                         "vtdata_resume_s": round(vtdata, 3), "ratio": round(lerobot / vtdata, 1)})  # fmt: skip
            print(f"{size:4d} episodes: LeRobot resume {lerobot:.3f} s (cached {cached:.3f} s), "
                  f"vtdata {vtdata:.3f} s ({lerobot / vtdata:.1f}x)")  # fmt: skip
    finally:
        recorder.close()
        env.close()
        shutil.rmtree(root.parent, ignore_errors=True)
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
