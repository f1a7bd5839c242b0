"""Real-time factor of recording: simulated seconds recorded per wall second, one process.

Usage: python bench/record.py [--task NAME|all] [--episodes 2] [--codec h264] [--hand-visual hull [mesh]]
                              [--workers 1 2 [--pin-first] [--unpinned]]
Prints, per task, the split (physics, IK, render, tactile, encoding) and, as its last line, one JSON
object with every task's figures. ``--hand-visual hull mesh`` records the same episodes once per way
of drawing the hand (``EnvConfig.hand_visual``), in this process, and prints each one's real-time
factor against the first's. With ``--workers N [N ...]``: ``vtdata record --workers N`` end to end
(start-up, simulation, encoding and the merge included) for each count on the same episodes, episodes per
hour and real-time factor per count, and the scaling against the first count (``--pin-first``: that one
pinned to one core, so the scaling is per core); for N > 1, when the output was opened, each worker was
ready and done (seconds after the call), and how long the merge took.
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
from teleop.env_config import VISUALS, EnvConfig
from teleop.tasks import names
from vtdata.collect.record import episode_seed, recording_spec, run_episode
from vtdata.dataset.recorder import Recorder
from vtdata.dataset.schema import FPS


def bench_task(task: str, episodes: int, codec: str, hand_visual: str = "hull") -> dict:
    out = Path(tempfile.mkdtemp(prefix="vtdata-bench-")) / "ds"
    t_setup = time.perf_counter()
    env = SimEnv(task, EnvConfig(hand_visual=hand_visual))
    recorder = Recorder(out, recording_spec(env, codec))  # imports LeRobot (and torch)
    setup = time.perf_counter() - t_setup
    sim_seconds = encode = buffer = 0.0
    t_start = time.perf_counter()
    for i in range(episodes):
        seed = episode_seed(0, i)
        demo = demos.load(task, "success", env.config.ctrl_dt, seed=seed)
        t0 = time.perf_counter()
        last = run_episode(env, demo, seed, 10_000, recorder)
        t1 = time.perf_counter()
        recorder.save_episode(seed, "success", last.success)
        encode += time.perf_counter() - t1
        sim_seconds += last.time
        buffer += t1 - t0
    wall = time.perf_counter() - t_start
    env.close()
    shutil.rmtree(out.parent, ignore_errors=True)
    t = dict(env.timings)
    sim_parts = sum(t.get(k, 0.0) for k in ("physics", "ik", "render", "tactile"))
    split = {k: round(t.get(k, 0.0), 3) for k in ("physics", "ik", "render", "tactile")}
    split["frame_buffering"] = round(buffer - sim_parts, 3)
    split["encoding_and_save"] = round(encode, 3)
    return {
        "task": task,
        "codec": codec,
        "hand_visual": hand_visual,
        "episodes": episodes,
        "sim_seconds": round(sim_seconds, 2),
        "wall_seconds": round(wall, 2),
        "real_time_factor": round(sim_seconds / wall, 3),
        "startup_s": round(setup, 2),
        "sim_only_real_time_factor": round(sim_seconds / sim_parts, 3),
        "split_s": split,
    }


def bench_workers(
    task: str, episodes: int, counts: list[int], pin_first: bool = False, unpinned: bool = False
) -> list[dict]:
    """Wall time of the whole ``record`` call per worker count (the same episodes each time); with
    ``pin_first`` the first count runs pinned to one core (its encoder and renderer threads too), the
    baseline that N workers on N cores are compared with; with ``unpinned`` each count > 1 runs again
    with ``--no-pin-workers``."""
    import logging

    from vtdata.collect.record import RecordConfig, record

    splits: list[dict] = []  # where a --workers run's time went, from record_parallel's log record

    class Split(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if hasattr(record, "split"):
                splits.append(record.split)

    log = logging.getLogger("vtdata.collect.parallel")
    log.addHandler(Split())
    log.setLevel(logging.INFO)
    rows = []
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    runs = [(n, pin) for n in counts for pin in ([True, False] if unpinned and n > 1 else [True])]
    for k, (workers, pin_workers) in enumerate(runs):
        out = Path(tempfile.mkdtemp(prefix="vtdata-bench-")) / "ds"
        pinned = pin_first and k == 0 and bool(cores)
        if pinned:
            os.sched_setaffinity(0, {cores[0]})
        splits.clear()
        start = time.perf_counter()
        try:
            new = record(
                RecordConfig(task=task, episodes=episodes, out=out, workers=workers, pin_workers=pin_workers),
                progress=False,
            )
        finally:
            if pinned:
                os.sched_setaffinity(0, set(cores))
        wall = time.perf_counter() - start
        shutil.rmtree(out.parent, ignore_errors=True)
        simulated = sum(r.length for r in new) / FPS  # [s]
        rows.append({"workers": workers, "pin_workers": pin_workers, "cores": 1 if pinned else len(cores),
                     "episodes": len(new), "wall_s": round(wall, 1),
                     "episodes_per_hour": round(3600 * len(new) / wall, 1),
                     "real_time_factor": round(simulated / wall, 3)})  # fmt: skip
        if splits:  # seconds after the call: output opened, each worker ready and done; the merge's length
            rows[-1]["split_s"] = {k: [round(x, 1) for x in v] if isinstance(v, list) else round(v, 1)
                                   for k, v in splits[0].items()}  # fmt: skip
    for row in rows:
        row["scaling"] = round(row["episodes_per_hour"] / rows[0]["episodes_per_hour"], 2)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="push", help="a task name, or 'all'")
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--codec", default="h264", help="h264 (vtdata default) or libsvtav1 (LeRobot default)")
    parser.add_argument("--hand-visual", nargs="+", default=["hull"], choices=VISUALS,
                        help="ways of drawing the hand to compare, each on the same episodes (the first is the baseline)")  # fmt: skip
    parser.add_argument("--workers", type=int, nargs="+", help="worker counts to compare (vtdata record --workers)")
    parser.add_argument("--pin-first", action="store_true", help="run the first worker count pinned to one core")
    parser.add_argument("--unpinned", action="store_true", help="also run each count > 1 with --no-pin-workers")
    args = parser.parse_args()
    tasks = names() if args.task == "all" else [args.task]
    if args.workers:
        rows = bench_workers(tasks[0], args.episodes, args.workers, args.pin_first, args.unpinned)
        for row in rows:
            unpinned = "" if row["pin_workers"] or row["workers"] == 1 else " --no-pin-workers"
            print(f"{tasks[0]} --workers {row['workers']}{unpinned} on {row['cores']} core(s): {row['episodes']} episodes in {row['wall_s']} s, "
                  f"{row['episodes_per_hour']} episodes/h, real-time factor {row['real_time_factor']:.2f}x, "
                  f"scaling {row['scaling']:.2f}x")  # fmt: skip
            if "split_s" in row:
                print("    seconds after the call: " + "; ".join(f"{k} {v}" for k, v in row["split_s"].items()))
        print(json.dumps({"task": tasks[0], "workers": rows}))
        return
    results = []
    for task in tasks:
        for visual in args.hand_visual:
            figures = bench_task(task, args.episodes, args.codec, visual)
            results.append(figures)
            _print_task(figures)
            base = next(r for r in results if r["task"] == task)
            if base is not figures:
                ratio = figures["real_time_factor"] / base["real_time_factor"]
                render = figures["split_s"]["render"] / max(base["split_s"]["render"], 1e-9)
                print(f"hand {visual} against hand {base['hand_visual']}: real-time factor {ratio:.2f}x, "
                      f"render time {render:.2f}x")  # fmt: skip
    summary = {f"{r['task']} (hand {r['hand_visual']})": r["real_time_factor"] for r in results}
    print(json.dumps({"real_time_factor_per_task": summary, "tasks": results}))


def _print_task(figures: dict) -> None:
    task, wall = figures["task"], figures["wall_seconds"]
    print(
        f"== {task} (hand {figures['hand_visual']}): {figures['episodes']} episodes, {figures['sim_seconds']} s simulated"
    )
    for key, value in figures["split_s"].items():
        print(f"{key:>18}: {value:7.3f} s  ({100 * value / wall:5.1f} %)")
    print(
        f"real-time factor: {figures['real_time_factor']:.3f}x (sim only {figures['sim_only_real_time_factor']:.2f}x); "
        f"start-up (model compile, LeRobot import; not in the factor): {figures['startup_s']:.1f} s"
    )


if __name__ == "__main__":
    main()
