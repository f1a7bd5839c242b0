"""``vtdata info``: summarize a dataset (episodes, frames, features, outcomes), or check it whole."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Summarize a vtdata LeRobot dataset: episodes, frames, task, success rate, counts per demonstrator "
        "mode, features. --check also verifies that LeRobot loads it and that every episode's frames and "
        "videos are present and decodable, reporting each problem in one line (exit 1 when there are any)."
    )
    parser.add_argument("dataset", type=Path, help="dataset folder")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--check", action="store_true", help="verify the whole dataset (decodes every video)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.dataset.check import check_dataset, summarize

    summary = summarize(args.dataset)
    problems = check_dataset(args.dataset) if args.check else None
    if args.json:
        print(json.dumps({**summary, **({"problems": problems} if problems is not None else {})}))
        return 1 if problems or summary["problem"] else 0
    print(f"{summary['path']}  (LeRobot {summary['codebase_version']}, robot {summary['robot_type']})")
    print(
        f"episodes: {summary['episodes']}   frames: {summary['frames']}   fps: {summary['fps']}   "
        f"task: {summary['task']}"
    )
    print(f"instruction: {summary['instruction']}")
    if summary["contact"] is not None:
        print("contact: " + ", ".join(f"{k} {v}" for k, v in summary["contact"].items()))
    rate = summary["success_rate"]
    print(f"success rate: {'n/a' if rate is None else f'{100 * rate:.0f} %'}")
    for mode, count in sorted(summary["modes"].items()):
        print(f"  mode {mode:<14} {count:>4} episode(s), {summary['successes_per_mode'][mode]} successful")
    print("features:")
    for key, ft in summary["features"].items():
        print(f"  {key:<40} {ft['dtype']:<8} {tuple(ft['shape'])}")
    if summary["layout"] == 1:
        print(
            f"(written by an earlier vtdata; `vtdata upgrade {args.dataset}` makes LeRobot's tools carry its metadata)"
        )
    if summary["problem"] and problems is None:
        print(f"problem: {summary['problem']}")
        return 1
    if problems is not None:
        for problem in problems:
            print(f"problem: {problem}")
        print("check: " + (f"{len(problems)} problem(s)" if problems else "ok (LeRobot loads it; every video decodes)"))
        return 1 if problems else 0
    return 0
