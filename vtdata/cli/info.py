"""``vtdata info``: summarize a dataset (episodes, frames, features, outcomes)."""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

from vtdata.errors import VtdataError


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    parser = sub.add_parser(name, help="summarize a dataset", description="Summarize a vtdata LeRobot dataset.")
    parser.add_argument("dataset", type=Path, help="dataset folder")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def summarize(root: Path) -> dict:
    from vtdata.recorder import read_episode_infos

    info_path = Path(root) / "meta" / "info.json"
    if not info_path.is_file():
        raise VtdataError(f"{root} is not a LeRobot dataset (no meta/info.json)")
    info = json.loads(info_path.read_text())
    episodes = read_episode_infos(root)
    modes = Counter(e.mode for e in episodes)
    outcomes = {m: sum(e.success for e in episodes if e.mode == m) for m in modes}
    return {
        "path": str(root),
        "codebase_version": info.get("codebase_version"),
        "robot_type": info.get("robot_type"),
        "episodes": info.get("total_episodes", 0),
        "frames": info.get("total_frames", 0),
        "fps": info.get("fps"),
        "tasks": sorted({e.task for e in episodes}),
        "success_rate": (sum(e.success for e in episodes) / len(episodes)) if episodes else None,
        "modes": dict(modes),
        "successes_per_mode": outcomes,
        "features": {k: {"dtype": v["dtype"], "shape": v["shape"]} for k, v in info.get("features", {}).items()},
    }


def run(args: argparse.Namespace) -> int:
    summary = summarize(args.dataset)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{summary['path']}  (LeRobot {summary['codebase_version']}, robot {summary['robot_type']})")
    print(
        f"episodes: {summary['episodes']}   frames: {summary['frames']}   fps: {summary['fps']}   tasks: {', '.join(summary['tasks'])}"
    )
    rate = summary["success_rate"]
    print(f"success rate: {'n/a' if rate is None else f'{100 * rate:.0f} %'}")
    for mode, count in sorted(summary["modes"].items()):
        print(f"  mode {mode:<10} {count:>4} episode(s), {summary['successes_per_mode'][mode]} successful")
    print("features:")
    for key, ft in summary["features"].items():
        print(f"  {key:<40} {ft['dtype']:<8} {tuple(ft['shape'])}")
    return 0
