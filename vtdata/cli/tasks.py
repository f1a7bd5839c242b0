"""``vtdata tasks``: list the registered tasks."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = "List the registered tasks with their demonstrator modes."
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from teleop.demos import modes
    from teleop.tasks import TASKS

    for name in sorted(TASKS):
        task = TASKS[name]
        print(f"{name:<18} {task.description}  [modes: {', '.join(modes(name))}]")
    return 0
