"""``vtdata study``: the CPU-scale planning study (record, encoders, world models, calibrated planning), resumable."""

from __future__ import annotations

import argparse

from vtdata.cli.fields import add_fields, from_args
from vtdata.eval.study_config import STAGES, StudyConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Record the training tasks, train one pair of offline encoders and a tiny VT-WM and V-WM, and evaluate "
        "planning under the paper's protocol with the oracle (the simulator itself), both models and the copy-last "
        "floor; then the held-out task with its demonstrations added. Every stage skips what it finds done in OUT, "
        "so a study can be stopped and run again (across sessions). Writes OUT/reports/report.md."
    )
    add_fields(parser, StudyConfig)
    parser.add_argument(
        "--stages", nargs="+", default=list(STAGES), help=f"stages to run, in order (default: all: {' '.join(STAGES)})"
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.errors import VtdataError
    from vtdata.eval.study import Study

    unknown = [s for s in args.stages if s not in STAGES]
    if unknown:
        raise VtdataError(f"Unknown stage(s) {unknown}. Stages: {', '.join(STAGES)}")
    report = Study(from_args(StudyConfig, args)).run(tuple(args.stages))
    print(f"Report: {report}")
    return 0
