"""One oracle CEM call from a trial's start towards its first subgoal, under several CEM settings: how far the
executed plan ends from the subgoal's state, and why (the wrist's rotation, the latent distance of the end frame).

Usage:
    python scripts/first_subgoal_search.py --dataset STUDY/data/push --seeds 10000 10001 \
        --settings 1:2 2:4 1:2:10:2 [--cost latent|privileged] [--subgoal-every 1.0] [--wrist-weight 1] [--out rows.jsonl]

Each setting is ``init_std:bound[:iterations[:noise_beta]]`` (CEM's initial spread and clip in plan units, its
iterations, its noise color; the paper's: ``1:2:10:0``). The planning episode is the paper protocol's with
intermediate subgoals every ``--subgoal-every`` s, CEM's spread from the dataset's own actions (``--action-scale
task``) and the hand from the subgoal held constant (``--hand-init goal --hand-constant``), as the study runs it.
Prints one JSON row per (seed, setting) and appends it to ``--out``; rows already there are skipped (resumable).
The figures of docs/study-log.md's "push's first subgoal" section came from this computation.
"""

from __future__ import annotations

import argparse
import dataclasses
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

from teleop.demos.base import quat_error_axis_angle
from teleop.env import SimEnv
from vtdata.dataset.reader import VtDataset
from vtdata.eval.plan import PlanEvalConfig, make_planner, oracle_encoder, setup_trial
from vtdata.eval.planners import Goal, Observation, reached, state_distance
from vtdata.eval.trials import action_scale
from vtwm.cem import CEMConfig


def rotation_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two wxyz unit quaternions [deg]."""
    return float(np.degrees(np.linalg.norm(quat_error_axis_angle(a, b))))


def setting(text: str) -> tuple[float, float, int, float]:
    values = [float(v) for v in text.split(":")]
    if not 2 <= len(values) <= 4:
        raise argparse.ArgumentTypeError(f"a setting is init_std:bound[:iterations[:noise_beta]], got {text!r}")
    init_std, bound, iterations, beta = (values + [10.0, 0.0][len(values) - 2 :])[:4]
    return init_std, bound, int(iterations), beta


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", type=Path, required=True, help="a recorded, encoded dataset of the task")
    parser.add_argument("--seeds", type=int, nargs="+", default=[10000, 10001, 10002, 10005])
    parser.add_argument("--settings", type=setting, nargs="+", default=[setting("1:2")])
    parser.add_argument("--cost", default="latent", choices=["latent", "privileged"])
    parser.add_argument("--subgoal-every", type=float, default=1.0)
    parser.add_argument("--wrist-weight", type=float, default=0.0, help="eval-plan --wrist-weight (0: none)")
    parser.add_argument("--out", type=Path, default=Path("first_subgoal_search.jsonl"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    root = args.dataset
    dataset = VtDataset(root)
    task = dataset.task
    scale = action_scale([root], root, PlanEvalConfig(task=task, action_scale="task"))  # the study's per-task scale
    encoder = oracle_encoder(root)
    env = SimEnv(task, dataset.env_config(render_tactile=True))
    base = CEMConfig(hand_init="goal", hand_constant=True)
    key = ("cost", "wrist_weight", "seed", "init_std", "bound", "iterations", "noise_beta")
    done = (
        {tuple(r.get(k, 0.0) for k in key) for r in map(json.loads, args.out.read_text().splitlines())}
        if args.out.exists()
        else set()
    )
    for seed in args.seeds:
        cfg = PlanEvalConfig(task=task, cem=base, protocol="paper", subgoal_every=args.subgoal_every,
                             action_scale="task", cost=args.cost, wrist_weight=args.wrist_weight)  # fmt: skip
        demo = setup_trial(env, cfg, seed)
        subgoal = demo.subgoals[0]
        assert subgoal.frame.scene is not None
        goal = Goal.of_frame(encoder.encode_scene(subgoal.frame.scene), subgoal.frame)
        for init_std, bound, iterations, beta in args.settings:
            if (args.cost, args.wrist_weight, seed, init_std, bound, iterations, beta) in done:
                continue
            cem = dataclasses.replace(base, init_std=init_std, bound=bound, iterations=iterations, noise_beta=beta)
            planner = make_planner("oracle", dataclasses.replace(cfg, cem=cem), root, scale)
            restored = env.restore(demo.start.state)
            assert restored is not None  # observed: the frame is rendered
            frame = restored
            start = state_distance(frame.wrist_pos, frame.env_state, goal)
            start_rotation = rotation_deg(frame.wrist_quat, subgoal.frame.wrist_quat)
            t0 = time.perf_counter()
            obs = Observation(torch.zeros(0), None, torch.zeros(0), env.snapshot(), (frame.wrist_pos, frame.wrist_quat))
            result = planner.plan(obs, goal, cem.horizon, seed * 1000, hand=goal.hand)
            seconds = time.perf_counter() - t0
            for step in scale.to_chunks(result.actions):  # executed open loop, as a trial does
                for action in step:
                    frame = env.step(action.numpy().astype(np.float64))
            planner.close()
            assert frame.scene is not None
            row = {
                "cost": args.cost, "wrist_weight": args.wrist_weight, "seed": seed, "phase": subgoal.phase, "init_std": init_std, "bound": bound,
                "iterations": iterations, "noise_beta": beta, "start_m": round(start, 4),
                "final_m": round(state_distance(frame.wrist_pos, frame.env_state, goal), 4),
                "reached": bool(reached(frame, goal)), "plan_cost": round(result.cost, 3),
                "latent_at_end": round(float((encoder.encode_scene(frame.scene) - goal.latent).flatten().norm()), 3),
                "start_rotation_deg": round(start_rotation, 1),
                "rotation_deg": round(rotation_deg(frame.wrist_quat, subgoal.frame.wrist_quat), 1),
                "arm_q_rad": round(float(np.linalg.norm(frame.arm_q - subgoal.frame.arm_q)), 3),
                "history": [round(h, 3) for h in result.history], "plan_s": round(seconds, 1),
            }  # fmt: skip
            print(json.dumps(row), flush=True)
            with args.out.open("a") as f:
                f.write(json.dumps(row) + "\n")
    env.close()


if __name__ == "__main__":
    main()
