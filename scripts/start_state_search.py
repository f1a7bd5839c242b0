"""The oracle's search through a scene encoder's latent cost, from recorded start states of episodes the encoder
never saw, towards the recorded state ``--ahead`` s later: how near the candidate with the lowest latent cost (the
one the oracle would execute) ends, split into starts at the reset (frame 0) and starts on the demonstrated path.

Usage:
    vtdata record --task push --episodes 8 --seed 1 --failure-rate 0 --max-seconds 40 --out HELDOUT
    python scripts/start_state_search.py HELDOUT STUDY/data/push --out base.json [--stride 60] [--ahead 1.0]
    python scripts/start_state_search.py HELDOUT REFINED/data/push --out refined.json --against base.json
    python scripts/start_state_search.py HELDOUT STUDY/data/push --out wide.json --stride 1000 --init-std 2 --bound 4

The search is :func:`vtdata.learning.planner_states.planner_frames` (the paper's CEM, the goal's hand held, the
dataset's action scale), 12 candidates kept per start; each start's result is kept beside ``--out`` as it finishes,
so a run resumes. ``--against`` pairs the starts with an earlier output; ``--stride`` longer than the episodes searches from the
reset only; ``--init-std --bound --iterations --noise-beta`` change CEM's search. The figures of docs/study-log.md's fifth
session came from this computation (then a script outside the repository, the same calls).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import torch

from vtdata.dataset.reader import VtDataset
from vtdata.learning.planner_states import planner_frames, start_states
from vtwm.cem import CEMConfig
from vtwm.encoders import ConvAutoencoder

KEEP = 12


def summary(cm: np.ndarray) -> dict:
    if not len(cm):  # e.g. no start on the path when --stride is longer than the episodes
        return {"n": 0}
    return {"n": len(cm), "mean_cm": round(float(cm.mean()), 2), "median_cm": round(float(np.median(cm)), 2),
            "min_cm": round(float(cm.min()), 2), "max_cm": round(float(cm.max()), 2),
            "within_2cm": int((cm <= 2.0).sum())}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("episodes", type=Path, help="a recorded dataset the encoder was not trained on")
    parser.add_argument("encoder", type=Path, help="the dataset whose scene encoder's latent cost is searched")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--stride", type=int, default=60, help="recorded frames between start states")
    parser.add_argument("--ahead", type=float, default=1.0, help="the goal: the recorded state this long after [s]")
    parser.add_argument("--against", type=Path, help="an earlier --out to pair the start states with")
    parser.add_argument("--init-std", type=float, default=1.0, help="CEM's initial spread (plan units)")
    parser.add_argument("--bound", type=float, default=2.0, help="CEM's clip (plan units)")
    parser.add_argument("--iterations", type=int, default=10, help="CEM's iterations")
    parser.add_argument("--noise-beta", type=float, default=0.0, help="CEM's noise color (0 white, 2 smooth)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    ds = VtDataset(args.episodes)
    encoder = ConvAutoencoder.load(VtDataset(args.encoder).encoder_path("scene")).eval()
    t0 = time.perf_counter()
    cem = CEMConfig(init_std=args.init_std, bound=args.bound, iterations=args.iterations, noise_beta=args.noise_beta)
    _, _, costs, gaps = planner_frames(
        ds, encoder, KEEP, args.stride, args.ahead, config=cem, cache=args.out.with_suffix(".starts")
    )  # each start's KEEP states, ascending in latent cost
    lengths = [len(ds.episode(e, []).columns["frame_index"]) for e in range(ds.total_episodes)]
    starts = [list(s) for s in start_states(lengths, round(args.ahead * ds.fps), args.stride)]  # as searched
    top = 100 * gaps.reshape(len(starts), KEEP)[:, 0]  # the executed candidate's distance [cm]
    reset = np.array([t == 0 for _, t in starts])
    row = {
        "episodes": str(args.episodes), "encoder": encoder.identity, "search": {k: getattr(args, k) for k in ("stride", "ahead", "init_std", "bound", "iterations", "noise_beta")}, "seconds": round(time.perf_counter() - t0, 1),
        "reset": summary(top[reset]), "on_path": summary(top[~reset]),
        "starts": starts, "top1_cm": [round(float(v), 2) for v in top],
        "top1_cost": [round(float(v), 3) for v in costs.reshape(len(starts), KEEP)[:, 0]],
    }  # fmt: skip
    if args.against:
        before = json.loads(args.against.read_text())
        if before["starts"] != starts:
            raise SystemExit(f"{args.against} searched other start states; run both on the same episodes and stride")
        earlier = np.asarray(before["top1_cm"])
        row["nearer_than_against"] = {
            "reset": int((top[reset] < earlier[reset]).sum()), "on_path": int((top[~reset] < earlier[~reset]).sum())
        }  # fmt: skip
    args.out.write_text(json.dumps(row, indent=1))
    print(json.dumps({k: v for k, v in row.items() if k not in ("starts", "top1_cm", "top1_cost")}))


if __name__ == "__main__":
    main()
