"""``vtdata replay``: an episode's stored actions through the simulator again, compared with the recording."""

from __future__ import annotations

import argparse
import json

from vtdata.cli.fields import add_fields, from_args
from vtdata.collect.replay import ReplayConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Replay a recorded episode: reset the simulator from its seed, step its stored actions and compare "
        "every frame with the recording (state, object poses, tactile wrenches, outcome). With --out, record "
        "the replay into another dataset, optionally with other camera or tactile settings. Exits 1 when the "
        "replay differs."
    )
    add_fields(parser, ReplayConfig, positional=("dataset",), metavar={"camera_hw": "H W", "tactile_hw": "H W"})
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.collect.replay import replay

    report = replay(from_args(ReplayConfig, args))
    if args.json:
        print(json.dumps({**report.__dict__, "out": str(report.out) if report.out else None,
                          "reproduced": report.reproduced}))  # fmt: skip
    else:
        verdict = "reproduced" if report.reproduced else f"DIFFERS from frame {report.first_divergence}"
        print(f"episode {report.episode} (seed {report.seed}, {report.frames} frames): {verdict}")
        for key, err in report.max_error.items():
            print(f"  {key}: max |replay - recorded| = {err:.3g}")
        print(f"  success: recorded {report.recorded_success}, replayed {report.replayed_success}")
        if report.out is not None:
            print(f"Recorded into {report.out}")
    return 0 if report.reproduced else 1
