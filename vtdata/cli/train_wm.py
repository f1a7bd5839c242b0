"""``vtdata train-wm``: train the visuo-tactile world model on a dataset's latent cache."""

from __future__ import annotations

import argparse
from pathlib import Path

from vtdata.errors import VtdataError


def add_parser(sub: argparse._SubParsersAction, name: str) -> None:
    parser = sub.add_parser(
        name,
        help="train the world model",
        description="Train the world model on the dataset's latent cache (run train-encoder and encode first).",
    )
    parser.add_argument(
        "--dataset",
        type=Path,
        nargs="+",
        required=True,
        help="dataset folder; several (one per task, encoded by one `train-encoder` run) train one multi-task model",
    )
    parser.add_argument(
        "--val-fraction", type=float, default=0.1, help="share of recorded episodes held out (default 0.1)"
    )
    parser.add_argument("--out", type=Path, required=True, help="run folder (checkpoint, log.jsonl, config.json)")
    parser.add_argument("--preset", default="tiny", help="model preset: tiny or paper (default tiny)")
    parser.add_argument("--steps", type=int, default=2000, help="optimizer steps (default 2000)")
    parser.add_argument("--batch-size", type=int, default=16, help="windows per step (default 16)")
    parser.add_argument("--no-tactile", action="store_true", help="the vision-only baseline (V-WM)")
    parser.add_argument(
        "--finetune-tactile",
        action="store_true",
        help="fine-tune the tactile encoder with the predictor, as the paper does with Sparsh "
        "(needs `vtdata encode DATASET --tactile-frames`)",
    )
    parser.add_argument("--resume", action="store_true", help="continue from OUT/ckpt.pt")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:

    from vtdata.latents import cache_specs, load_caches, tactile_encoders
    from vtwm.model import preset
    from vtwm.train import TrainConfig, Trainer

    ckpt = args.out / "ckpt.pt"
    if ckpt.exists() and not args.resume:
        raise VtdataError(f"{ckpt} exists; pass --resume to continue it, or choose another --out")
    if args.resume and not ckpt.exists():
        raise VtdataError(f"--resume: no checkpoint at {ckpt}")
    if args.finetune_tactile and args.no_tactile:
        raise VtdataError("--finetune-tactile and --no-tactile exclude each other: the vision-only model has no touch")
    datasets = [Path(d).resolve() for d in args.dataset]
    if len(set(datasets)) < len(datasets):
        raise VtdataError(f"--dataset names a folder twice: {' '.join(str(d) for d in args.dataset)}")
    data = load_caches(datasets, use_tactile=not args.no_tactile, tactile_frames=args.finetune_tactile)
    encoders = None
    if args.finetune_tactile:
        specs = {str(d): cache_specs(d)["tactile"] for d in datasets}
        if len(set(specs.values())) > 1:
            raise VtdataError(f"the datasets' tactile encoders differ: {specs}")
        encoders, _ = tactile_encoders(datasets[0], specs[str(datasets[0])])
    shapes = {"vision_tokens": data.vision[0].shape[1], "vision_dim": data.vision[0].shape[2]}
    if data.tactile:
        shapes.update(tactile_tokens=data.tactile[0].shape[1], tactile_dim=data.tactile[0].shape[2])
    model_cfg = preset(args.preset, use_tactile=not args.no_tactile, **shapes)
    train_cfg = TrainConfig(
        steps=args.steps,
        batch_size=args.batch_size,
        warmup=min(100, args.steps // 10),
        finetune_tactile=args.finetune_tactile,
        val_fraction=args.val_fraction,
    )
    # eval-plan / eval-rollouts find the training data here ("dataset": the first, for older readers)
    meta = {"dataset": str(datasets[0]), "datasets": [str(d) for d in datasets]}
    trainer = Trainer(data, model_cfg, train_cfg, args.out, tactile_encoders=encoders, meta=meta)
    if args.resume:
        trainer.load(ckpt)
    rows = trainer.fit()
    last = rows[-1] if rows else {"step": trainer.step, "loss": float("nan")}
    print(f"Trained to step {last['step']}: loss {last['loss']:.4f}; checkpoint {ckpt}")
    return 0
