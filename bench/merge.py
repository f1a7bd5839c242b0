"""Where the time of merging ``--workers`` shards goes, as the merged dataset grows.

Usage: python bench/merge.py [--shards 2 8 16] [--per-shard 4] [--seconds 3]

``vtdata record --workers N`` ends by merging the workers' shards into OUT
(:func:`vtdata.collect.merge.merge_shards`: the sources staged with their episodes' metadata in one
file, LeRobot's ``aggregate_datasets``, the episode-file index
fix, the raw logs carried over, then a check that LeRobot loads the result and the merged episodes'
first and last frames decode). The bench records one shard of ``--per-shard`` push episodes (full sensor
suite, cut at ``--seconds`` of simulated time), copies it into S shard folders (the merge reads them as
any shards) and times the merge for each S, split by step (wall clock). The last line is one JSON object
with the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from teleop.env import EnvConfig
from vtdata.collect.merge import merge_shards, shards_root
from vtdata.collect.parallel import open_output, record_shard
from vtdata.collect.record import RecordConfig
from vtdata.dataset.reader import VtDataset

STEPS = (
    "stage_episode_metadata",
    "aggregate_datasets",
    "fix_episode_file_indices",
    "_carry_files",
    "_check_merged",
    "_shard_sources",
)
# inside aggregate_datasets (LeRobot's own steps; their time is also in its figure)
INNER = ("aggregate_videos", "aggregate_data", "aggregate_metadata", "finalize_aggregation")


def timed_steps() -> dict[str, float]:
    """Wrap each merge step of :data:`STEPS` with a wall-clock timer; returns the seconds, filled as they run."""
    import lerobot.datasets.aggregate as aggregate

    from vtdata.collect import merge

    seconds = dict.fromkeys(STEPS + INNER, 0.0)
    for name in STEPS + INNER:
        module = merge if name in STEPS and name != "aggregate_datasets" else aggregate
        inner = getattr(module, name)

        def wrapper(*args, _inner=inner, _name=name, **kwargs):
            start = time.perf_counter()
            try:
                return _inner(*args, **kwargs)
            finally:
                seconds[_name] += time.perf_counter() - start

        setattr(module, name, wrapper)
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--shards", type=int, nargs="+", default=[2, 8, 16], help="shard counts to merge")
    parser.add_argument("--per-shard", type=int, default=4, help="episodes per shard")
    parser.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per episode")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="vtdata-bench-merge-"))
    config = RecordConfig(task="push", episodes=args.per_shard, out=work / "template", max_seconds=args.seconds)
    env_config = EnvConfig()
    try:
        # the jobs of a fresh output (nothing recorded yet), recorded into one template shard
        env, _, recorder, _, jobs = open_output(dataclasses.replace(config, out=work / "plan"), env_config)
        env.close()
        recorder.close()
        start = time.perf_counter()
        record_shard(work / "template", jobs, config, env_config)
        print(f"recorded a {args.per_shard}-episode shard in {time.perf_counter() - start:.1f} s", flush=True)
        rows = []
        steps = timed_steps()
        for count in args.shards:
            out = work / f"out{count}"
            for k in range(count):
                shutil.copytree(work / "template", shards_root(out) / f"shard-{k:03d}")
            clean = frozenset(f"shard-{k:03d}" for k in range(count))  # as after workers that ended normally
            steps.update(dict.fromkeys(STEPS + INNER, 0.0))
            start = time.perf_counter()
            merged = merge_shards(out, clean)
            total = time.perf_counter() - start
            assert merged == count * args.per_shard == VtDataset(out).total_episodes
            rows.append(
                {
                    "shards": count,
                    "episodes": merged,
                    "merge_s": round(total, 2),
                    **{k: round(v, 2) for k, v in steps.items()},
                }
            )
            print(
                f"{count:3d} shards, {merged:4d} episodes: merge {total:6.1f} s ("
                + ", ".join(f"{k} {steps[k]:.1f}" for k in STEPS)
                + f", other {total - sum(steps[k] for k in STEPS):.1f}), {total / merged:.2f} s per episode\n"
                + "    in aggregate_datasets: "
                + ", ".join(f"{k} {steps[k]:.1f}" for k in INNER)
                + f", the sources' metadata loaded and the rest {steps['aggregate_datasets'] - sum(steps[k] for k in INNER):.1f}",
                flush=True,
            )
            shutil.rmtree(out)
        print(json.dumps({"per_shard": args.per_shard, "seconds": args.seconds, "rows": rows}))
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
