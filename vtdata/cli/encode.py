"""``vtdata encode``: run the dataset's encoders once over every frame into a latent cache."""

from __future__ import annotations

import argparse

from vtdata.cli.fields import add_fields, from_args
from vtdata.learning.cache import EncodeConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Encode every frame with the dataset's encoders (DATASET/encoders/) into a memory-mappable latent cache "
        "under DATASET/latents/, keyed by the encoders' identity."
    )
    add_fields(parser, EncodeConfig, positional=("dataset",))
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.learning.cache import encode_dataset

    config = from_args(EncodeConfig, args)
    folder = encode_dataset(config)
    print(f"Latent cache: {folder}")
    print(f"Next: vtdata train-wm --dataset {config.dataset} --out runs/wm")
    return 0
