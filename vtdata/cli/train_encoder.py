"""``vtdata train-encoder``: train the offline scene and tactile autoencoders on datasets' frames."""

from __future__ import annotations

import argparse

from vtdata.cli.fields import add_fields, from_args
from vtdata.learning.encoders import EncoderTrainConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Train the scene and tactile convolutional autoencoders on a dataset's own frames; they are saved in "
        "DATASET/encoders/. With several datasets (one per task, for a multi-task world model), one pair is "
        "trained on all of them and saved into each."
    )
    add_fields(parser, EncoderTrainConfig, positional=("datasets",), metavar={"scene_hw": "H W", "tactile_hw": "H W"})
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.learning.encoders import train_encoders

    config = from_args(EncoderTrainConfig, args)
    for name, paths in train_encoders(config).items():
        print(f"{name} encoder: {', '.join(str(p) for p in paths)}")
    print("Next: " + "; ".join(f"vtdata encode {d}" for d in config.datasets))
    return 0
