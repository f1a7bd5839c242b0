"""``vtdata upgrade``: rewrite a dataset of an earlier vtdata (metadata in meta/vtdata/) into the current layout."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Rewrite a dataset recorded by vtdata < 0.2 (per-episode records, recording description and tactile "
        "backgrounds in meta/vtdata/) into the current layout (the metadata inside LeRobot's features, the "
        "per-episode records as columns), through LeRobot's own add_features, so LeRobot's editing tools "
        "carry it. The original is kept beside it as DATASET.layout1."
    )
    parser.add_argument("dataset", type=Path, help="dataset folder")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.dataset.legacy import upgrade

    kept = upgrade(args.dataset)
    print(f"Upgraded {args.dataset}; the original is kept in {kept} (remove it once you have checked the result)")
    return 0
