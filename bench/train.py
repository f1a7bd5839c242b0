"""World-model training speed on CPU: samples/s and tokens/s of the ``tiny`` preset.

Usage: python bench/train.py [--steps 30] [--batch 16] [--threads N]
Synthetic latents of the preset's shapes (what a latent cache feeds the trainer); the last line is one
JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vtwm.model import preset
from vtwm.train import LatentEpisodes, TrainConfig, Trainer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    results = []
    for tactile in (True, False):
        cfg = preset("tiny", use_tactile=tactile)
        rng = np.random.default_rng(0)
        eps = 8
        data = LatentEpisodes(
            [rng.normal(size=(60, cfg.vision_tokens, cfg.vision_dim)).astype(np.float32) for _ in range(eps)],
            [rng.normal(size=(60, cfg.action_chunk, cfg.action_dim)).astype(np.float32) for _ in range(eps)],
            [rng.normal(size=(60, cfg.tactile_tokens, cfg.tactile_dim)).astype(np.float32) for _ in range(eps)]
            if tactile
            else [],
            "bench",
        )
        train = TrainConfig(steps=args.steps + 3, batch_size=args.batch, warmup=1, val_fraction=0.0, ckpt_every=10**9)
        trainer = Trainer(data, cfg, train, Path(tempfile.mkdtemp()))
        for _ in range(3):  # warm up
            trainer.train_step()
        t0 = time.perf_counter()
        for _ in range(args.steps):
            trainer.train_step()
        dt = time.perf_counter() - t0
        samples = args.steps * args.batch / dt
        tokens = samples * cfg.context * (cfg.state_tokens + cfg.action_chunk)
        row = {
            "model": "VT-WM" if tactile else "V-WM",
            "params": trainer.model.num_params(),
            "batch": args.batch,
            "context": cfg.context,
            "horizon": train.horizon,
            "steps_per_s": round(args.steps / dt, 2),
            "samples_per_s": round(samples, 1),
            "tokens_per_s": round(tokens),
        }
        print(
            f"{row['model']}: {row['samples_per_s']} windows/s, {row['tokens_per_s']} tokens/s ({row['params']} params)"
        )
        results.append(row)
    print(json.dumps({"bench": "train", "threads": torch.get_num_threads(), "results": results}))


if __name__ == "__main__":
    main()
