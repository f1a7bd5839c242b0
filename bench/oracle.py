"""Time of one oracle CEM call (the true simulator as the model), latent, latent+touch and privileged cost, one core.

Usage: python bench/oracle.py [--dataset DIR] [--task push] [--seed 10000] [--threads 1]
DIR needs encoders and a latent cache (`vtdata train-encoder`, `vtdata encode`); without it, a 2-episode
dataset is recorded and given 30-step encoders in a temporary folder (the timing does not depend on how
well the encoder is trained). From the paper protocol's start of trial ``seed``, towards its first subgoal,
with the default CEM (P=36, N=10, H=12). The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import torch

from teleop.env import SimEnv
from vtdata.cli import main as cli_main
from vtdata.collect.record import RecordConfig, record
from vtdata.dataset.reader import VtDataset
from vtdata.eval.plan import PlanEvalConfig, make_planner, oracle_encoder, setup_trial
from vtdata.eval.planners import Goal, Observation
from vtdata.learning.cache import load_caches
from vtwm.cem import ActionScale, CEMConfig


def small_dataset(task: str) -> Path:
    root = Path(tempfile.mkdtemp(prefix="vtdata-bench-")) / task
    record(RecordConfig(task=task, episodes=2, out=root, failure_rate=0.0, max_seconds=4.0), progress=False)
    assert cli_main(["train-encoder", str(root), "--steps", "30"]) == 0
    assert cli_main(["encode", str(root)]) == 0
    return root


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", type=Path)
    parser.add_argument("--task", default="push")
    parser.add_argument("--seed", type=int, default=10_000)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(1)
    root = args.dataset or small_dataset(args.task)
    cem = CEMConfig()
    scale = ActionScale.from_chunks(np.concatenate(load_caches([root], use_tactile=False).actions))
    encoder = oracle_encoder(root, touch=True)
    env = SimEnv(args.task, VtDataset(root).env_config(render_tactile=True))
    cfg = PlanEvalConfig(task=args.task, cem=cem, threads=args.threads)
    demo = setup_trial(env, cfg, args.seed)
    env.restore(demo.start.state)
    milestone = demo.subgoals[0]
    assert milestone.frame.scene is not None
    goal = Goal.of_frame(encoder.encode_scene(milestone.frame.scene), milestone.frame)
    goal.touch = encoder.encode_touch(milestone.frame)
    obs = Observation(torch.zeros(0), None, torch.zeros(0), env.snapshot())
    figures = {}
    for cost in ("latent", "latent+touch", "privileged"):
        cfg = PlanEvalConfig(task=args.task, cem=cem, cost=cost, threads=args.threads)
        planner = make_planner("oracle", cfg, root, scale, live=encoder)
        start = time.perf_counter()
        planner.plan(obs, goal, cem.horizon, 0)
        figures[cost] = round(time.perf_counter() - start, 2)
        planner.close()
        print(f"oracle, {cost} cost: one CEM call (P={cem.population}, N={cem.iterations}, H={cem.horizon}) "
              f"in {figures[cost]} s with {args.threads} physics thread(s)")  # fmt: skip
    env.close()
    print(json.dumps({"task": args.task, "threads": args.threads, "cem_call_s": figures}))


if __name__ == "__main__":
    main()
