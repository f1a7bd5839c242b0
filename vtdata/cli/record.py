"""``vtdata record``: record scripted demonstrations into a LeRobot dataset."""

from __future__ import annotations

import argparse

from teleop.env_config import EnvConfig
from teleop.tactile.config import TactileConfig
from vtdata.cli.fields import add_fields, from_args
from vtdata.cli.options import add_exist_options, exist_mode, tactile_size
from vtdata.collect.record import RecordConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = "Record scripted demonstrations (with failures, on purpose) into a LeRobot v3 dataset."
    add_fields(parser, RecordConfig, skip=("exist", "ray"))
    parser.add_argument(
        "--ray", nargs="?", const="auto", default=None, metavar="ADDRESS",
        help="record as Ray tasks on the Ray cluster at ADDRESS (alone: auto, the cluster this machine is in; "
        "local: one started for the run); needs pip install 'vtdata[ray]' and storage every node sees",
    )  # fmt: skip
    size = f"{TactileConfig.height}x{TactileConfig.width}"
    parser.add_argument(
        "--tactile-size", type=tactile_size, default=None, help=f"tactile image HEIGHTxWIDTH [px] (default: {size})"
    )
    add_fields(
        parser, EnvConfig, ["tactile_rate", "proprio_rate", "camera_pos", "camera_target", "arm_visual", "hand_visual"]
    )
    add_exist_options(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.collect import stop
    from vtdata.collect.record import record
    from vtdata.dataset.reader import VtDataset, is_dataset

    config = from_args(RecordConfig, args, exist=exist_mode(args))
    tactile = TactileConfig() if args.tactile_size is None else TactileConfig(*args.tactile_size)
    env_config = from_args(EnvConfig, args, tactile=tactile)
    try:
        with stop.catching():
            new = record(config, env_config)
    except KeyboardInterrupt:
        saved = VtDataset(config.out).total_episodes if is_dataset(config.out) else 0
        print(f"Interrupted: {saved} finished episode(s) are saved in {config.out}; add more with --resume.")
        return 130
    total = VtDataset(config.out).total_episodes
    ok = sum(i.success for i in new)
    print(f"Recorded {len(new)} episode(s) of '{config.task}' ({ok} successful) into {config.out} ({total} in all).")
    print(f"Inspect it:   vtdata info {config.out}")
    print(f"View it:      vtdata view {config.out} --episode 0   (Rerun; --save FILE.rrd without a display)")
    print(
        'Load it:      python -c "from lerobot.datasets.lerobot_dataset import LeRobotDataset; '
        f"print(LeRobotDataset('vtdata/{config.out.name}', root='{config.out}', video_backend='pyav'))\""
    )
    return 0
