"""World-model training speed on CPU, and the latent cache's read speed against video decoding.

Usage: python bench/train.py [--steps 30] [--batch 16] [--threads N] [--windows 20] [--dataset DIR]
Training: samples/s and tokens/s of the ``tiny`` preset on synthetic latents of its shapes. Cache: random
9-frame 6 Hz windows read from a latent cache, against decoding the same windows (scene + four tactile
videos) through ``LeRobotDataset`` with ``delta_timestamps``; without ``--dataset`` a small push dataset
is recorded, and its encoders trained briefly, in a temporary folder. The last line is one JSON object.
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

from vtwm.data import LatentEpisodes
from vtwm.model import preset
from vtwm.train import TrainConfig, Trainer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument("--windows", type=int, default=20, help="windows decoded through LeRobotDataset")
    parser.add_argument("--dataset", type=Path, default=None, help="a recorded dataset (default: record one)")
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
        train = TrainConfig(steps=args.steps + 3, batch_size=args.batch, warmup=1, val_fraction=0.0, save_every=10**9)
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
    cache = bench_cache(args.dataset, args.windows)
    print(
        f"cache: {cache['cache_windows_per_s']} windows/s, LeRobotDataset video decoding: "
        f"{cache['decode_windows_per_s']} windows/s, ratio {cache['ratio']}x"
    )
    print(json.dumps({"bench": "train", "threads": torch.get_num_threads(), "results": results, "cache": cache}))


def bench_cache(dataset: Path | None, windows: int) -> dict:
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from vtdata.collect.record import RecordConfig, record
    from vtdata.dataset import VtDataset, schema
    from vtdata.errors import VtdataError
    from vtdata.learning.cache import EncodeConfig, encode_dataset, find_cache
    from vtdata.learning.encoders import EncoderTrainConfig, train_encoders
    from vtwm.latents import load_cache

    if dataset is None:
        dataset = Path(tempfile.mkdtemp(prefix="vtdata-bench-")) / "push"
        record(RecordConfig(task="push", episodes=2, out=dataset, seed=0, failure_rate=0.0), progress=False)
    if not VtDataset(dataset).encoder_path("scene").is_file():
        train_encoders(EncoderTrainConfig([dataset], steps=20))
    try:
        folder = find_cache(dataset)
    except VtdataError:  # not encoded yet
        folder = encode_dataset(EncodeConfig(dataset))
    context, rate = 9, 6.0
    t0 = time.perf_counter()
    data = load_cache(folder)
    g = torch.Generator().manual_seed(0)
    reads = max(windows * 10, 100)
    for _ in range(reads):
        data.windows(list(range(len(data))), context, 1, g)
    cache_rate = reads / (time.perf_counter() - t0)
    keys = [schema.SCENE_KEY] + [schema.tactile_key(f) for f in VtDataset(dataset).fingers]
    deltas = {k: [i / rate for i in range(context)] for k in keys}
    ds = LeRobotDataset("vtdata/b", root=dataset, delta_timestamps=deltas, video_backend="pyav")
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for i in rng.integers(0, len(ds) - int(context * 30 / rate), size=windows):
        ds[int(i)]
    decode_rate = windows / (time.perf_counter() - t0)
    return {
        "cache_windows_per_s": round(cache_rate, 1),
        "decode_windows_per_s": round(decode_rate, 2),
        "ratio": round(cache_rate / decode_rate, 1),
        "context": context,
    }


if __name__ == "__main__":
    main()
