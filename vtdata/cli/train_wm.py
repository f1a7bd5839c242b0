"""``vtdata train-wm``: train the visuo-tactile world model on datasets' latent caches."""

from __future__ import annotations

import argparse

from vtdata.cli.fields import add_fields, from_args
from vtdata.learning.train import TrainWMConfig
from vtwm.train import TrainConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Train the world model on the datasets' latent caches (run train-encoder and encode first). "
        "SIGINT/SIGTERM write a checkpoint before exiting; --resume continues it exactly."
    )
    add_fields(parser, TrainWMConfig, required=("dataset", "out"))
    trained = ["steps", "batch_size", "lr", "warmup", "horizon", "val_fraction", "eval_every", "save_every", "seed"]
    add_fields(parser, TrainConfig, [*trained, "plan_weight", "plan_rank_weight", "plan_records", "plan_candidates"])
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.learning.train import train_world_model
    from vtwm.diagnostics import report_lines
    from vtwm.train import TrainingInterrupted

    config = from_args(TrainWMConfig, args)
    try:
        result = train_world_model(config, from_args(TrainConfig, args))
    except TrainingInterrupted as stop:
        print(f"Interrupted at step {stop.step}: checkpoint {stop.checkpoint}; continue with --resume.")
        return 130
    if not result["trained"]:
        print(f"{result['checkpoint']} is already trained to step {result['step']}; raise --steps to train on.")
    else:
        print(f"Trained to step {result['step']}: loss {result['loss']:.4f}; checkpoint {result['checkpoint']}")
    for line in report_lines(result["imagination"], f"imagination ({result['imagination'].get('split', '')})"):
        print(line)
    return 0
