"""``vtdata train-encoder``: train the offline scene and tactile autoencoders on a dataset."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    parser = sub.add_parser(
        name,
        help="train the offline encoders",
        description="Train the scene and tactile convolutional autoencoders on a dataset's own frames; "
        "they are saved in DATASET/encoders/. With several datasets (one per task, for a multi-task world "
        "model), one pair is trained on all of them and saved into each.",
    )
    parser.add_argument("dataset", type=Path, nargs="+", help="dataset folder(s)")
    parser.add_argument("--steps", type=int, default=1500, help="optimizer steps per autoencoder (default 1500)")
    parser.add_argument("--every", type=int, default=3, help="use every N-th frame (default 3)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.latents import train_encoders

    for name, paths in train_encoders(list(args.dataset), steps=args.steps, every=args.every).items():
        print(f"{name} encoder: {', '.join(str(p) for p in paths)}")
    print("Next: " + "; ".join(f"vtdata encode {d}" for d in args.dataset))
    return 0
