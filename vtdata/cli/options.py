"""Options several commands share."""

from __future__ import annotations

import argparse


def add_exist_options(parser: argparse.ArgumentParser) -> None:
    """``--resume`` / ``--overwrite`` for commands that write a dataset (read back with :func:`exist_mode`)."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--resume", action="store_true", help="add episodes to an existing dataset")
    group.add_argument(
        "--overwrite", action="store_true", help="replace an existing dataset (only a dataset or an empty folder)"
    )


def exist_mode(args: argparse.Namespace) -> str:
    """What to do with an existing dataset: ``resume``, ``overwrite`` or ``error``."""
    return "resume" if args.resume else "overwrite" if args.overwrite else "error"


def tactile_size(text: str) -> tuple[int, int]:
    """argparse type of ``--tactile-size HEIGHTxWIDTH``."""
    try:
        height, width = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must look like HEIGHTxWIDTH, e.g. 120x160; got {text!r}") from None
    return height, width
