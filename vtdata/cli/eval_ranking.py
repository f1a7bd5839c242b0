"""``vtdata eval-ranking``: does a world model's imagined cost order CEM's candidates as the simulator would?"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vtdata.cli.eval_plan import add_plan_settings
from vtdata.cli.fields import from_args
from vtdata.eval.plan_config import PlanEvalConfig
from vtwm.cem import CEMConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Per trial seed and subgoal, draw CEM's first candidates as eval-plan would, run them in the true "
        "simulator and imagine them with each checkpoint; report how each model's latent cost ranks them "
        "against the real one and the privileged distance, and how far the candidate it picks ends from the "
        "subgoal. Writes OUT (JSON) and OUT.md."
    )
    parser.add_argument("--task", nargs="+", required=True, help="task name(s) (see `vtdata tasks`)")
    parser.add_argument("--checkpoint", nargs="+", required=True, help="one or more RUN/ckpt.pt (world models)")
    parser.add_argument("--out", type=Path, default=Path("ranking.json"), help="report file (default: ranking.json)")
    parser.add_argument(
        "--dataset", type=Path, nargs="+", help="the training dataset(s) (default: those the checkpoints name)"
    )
    parser.add_argument(
        "--near-goal",
        type=float,
        default=0.25,
        help="also rank candidates drawn at each subgoal's own state with this factor on the spread (0: not)",
    )
    parser.add_argument(
        "--refine",
        type=int,
        default=5,
        help="also rank candidates drawn after this many CEM iterations on the wrist term alone (0: not)",
    )
    parser.add_argument(
        "--save-outcomes",
        type=Path,
        metavar="DIR",
        help="also write every ranked candidate's true outcome to DIR/TASK.pt, to train a world model on "
        "(train-wm --plan-outcomes); use trial seeds (--seed) apart from the evaluation's",
    )
    add_plan_settings(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from teleop.errors import InvalidName
    from teleop.tasks import names as task_names
    from vtdata.errors import VtdataError
    from vtdata.eval.plan_ranking import rank_plans, ranking_markdown

    for task in args.task:
        if task not in task_names():
            raise InvalidName("task", task, task_names())
    if args.goal_dataset:
        raise VtdataError("eval-ranking ranks towards the demonstrator's subgoals; drop --goal-dataset")
    cem = from_args(CEMConfig, args, seed=0)
    if args.save_outcomes is not None:
        args.save_outcomes.mkdir(parents=True, exist_ok=True)
    reports = [
        rank_plans(
            args.checkpoint,
            from_args(PlanEvalConfig, args, task=task, cem=cem),
            args.dataset,
            args.near_goal,
            refine=args.refine,
            save_outcomes=None if args.save_outcomes is None else args.save_outcomes / f"{task}.pt",
        )
        for task in dict.fromkeys(args.task)
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(reports[0] if len(reports) == 1 else {"tasks": reports}, indent=2))
    markdown = ranking_markdown(reports)
    args.out.with_suffix(".md").write_text(markdown)
    print(markdown)
    print(f"Wrote {args.out} and {args.out.with_suffix('.md')}")
    return 0
