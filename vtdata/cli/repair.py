"""``vtdata repair``: make a dataset whole again after a crash, without losing a finished episode."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Roll back an episode save that was interrupted (kill, power loss, full disk): LeRobot's bookkeeping "
        "is restored from the save's journal and the files it added are removed, so the dataset holds exactly "
        "its finished episodes; then check the dataset as `vtdata info --check` does."
    )
    parser.add_argument("dataset", type=Path, help="dataset folder")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.dataset.check import check_dataset
    from vtdata.dataset.lock import FolderLock
    from vtdata.dataset.reader import VtDataset
    from vtdata.dataset.recorder import repair

    with FolderLock(args.dataset):
        changed = repair(args.dataset)
    problems = check_dataset(args.dataset)
    for problem in problems:
        print(f"problem: {problem}")
    if not problems:
        n = VtDataset(args.dataset).total_episodes
        print(
            f"{args.dataset}: {n} episode(s), sound"
            + (f" ({len(changed)} file(s) restored or removed)" if changed else "")
        )
    return 1 if problems else 0
