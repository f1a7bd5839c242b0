"""``vtdata convert``: raw MCAP logs -> a LeRobot dataset, every stream resampled by timestamp."""

from __future__ import annotations

import argparse

from vtdata.cli.fields import add_fields, from_args
from vtdata.cli.options import add_exist_options, exist_mode
from vtdata.ingest.convert import ConvertConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Resample every stream of each MCAP log (one episode per file, as `vtdata record --raw-log` writes them) "
        "onto the dataset's frame clock: the latest sample at or before each frame time, within the stream's "
        "tolerance; frames a stream misses are left out and reported."
    )
    add_fields(parser, ConvertConfig, skip=("exist",), positional=("files",), required=("out",))
    add_exist_options(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.ingest.convert import convert

    config = from_args(ConvertConfig, args, exist=exist_mode(args))
    report = convert(config)
    for path, why in report.truncated.items():
        print(f"{path}: converted up to where it stops ({why})")
    for path, gaps in report.gaps.items():
        print(f"{path}: frames left out: " + ", ".join(f"{k} missed {len(v)}" for k, v in gaps.items()))
    print(f"Converted {len(report.episodes)} episode(s) into {config.out}")
    return 0
