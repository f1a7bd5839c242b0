"""``vtdata eval-plan``: plan with world models by CEM in the simulator; success rates with 95 % intervals."""

from __future__ import annotations

import argparse
from pathlib import Path

from vtdata.cli.fields import add_fields, from_args
from vtdata.eval.plan_config import PlanEvalConfig
from vtwm.cem import CEMConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "For each checkpoint, plan by CEM in the model's imagination towards a goal image and execute "
        "the plan in the simulator, over seeded initial states; writes OUT (JSON), OUT.md and OUT.png."
    )
    parser.add_argument(
        "--task", nargs="+", required=True, help="task name(s) (see `vtdata tasks`); several give one table"
    )
    parser.add_argument(
        "--checkpoint",
        nargs="+",
        required=True,
        help="one or more RUN/ckpt.pt, or the reference planners oracle (the simulator itself), copy-last, random",
    )
    parser.add_argument("--out", type=Path, default=Path("report.json"), help="report file (default: report.json)")
    parser.add_argument(
        "--dataset",
        type=Path,
        nargs="+",
        help="the training dataset(s) (default: those the checkpoint names; the reference planners need it)",
    )
    add_plan_settings(parser)
    parser.add_argument(
        "--view", action="store_true", help="log each trial's first plan, imagined vs executed, to Rerun"
    )
    parser.add_argument("--save", type=Path, help="with --view: write the recording to this .rrd file")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="keep the trials an earlier run with the same OUT and settings finished (each trial is kept in "
        "OUT's folder as OUT-stem.TASK.NAME.trials.jsonl as it finishes, until the report is written)",
    )
    parser.set_defaults(run=run)


def add_plan_settings(parser: argparse.ArgumentParser) -> None:
    """The evaluation's settings (:class:`PlanEvalConfig`, CEM's) and ``--goal-dataset``: eval-plan's and
    eval-ranking's."""
    add_fields(parser, PlanEvalConfig, skip=("task", "goal_dataset", "cem"))
    parser.add_argument(
        "--goal-dataset",
        type=Path,
        nargs="+",
        help="held-out episodes whose successful last frames are goals (one dataset per task)",
    )
    add_fields(
        parser,
        CEMConfig,
        [
            "population",
            "iterations",
            "horizon",
            "elites",
            "init_std",
            "bound",
            "noise_beta",
            "hand_init",
            "hand_constant",
        ],
    )


def run(args: argparse.Namespace) -> int:
    from teleop.errors import InvalidName
    from teleop.tasks import names as task_names
    from vtdata.eval.report import model_names, plan_markdown, plan_plot, plan_report, tasks_plan_report, write_report
    from vtdata.eval.trials import evaluate_plans

    for task in args.task:  # every name checked before the first trial runs
        if task not in task_names():
            raise InvalidName("task", task, task_names())
    cem = from_args(CEMConfig, args, seed=0)
    view = args.view or args.save is not None
    traces: dict[str, list[dict]] = {}
    reports, roots = {}, []
    configs = {
        task: from_args(
            PlanEvalConfig,
            args,
            task=task,
            goal_dataset=_goal_dataset(args.goal_dataset, task) if args.goal == "dataset" else None,
            cem=cem,
        )
        for task in dict.fromkeys(args.task)
    }
    logs = []
    for task, cfg in configs.items():
        models = {}
        for name, ckpt in zip(model_names(args.checkpoint), args.checkpoint, strict=True):
            trace = traces.setdefault(f"{task}/{name}" if len(args.task) > 1 else name, [])
            logs.append(args.out.with_name(f"{args.out.stem}.{task}.{name}.trials.jsonl"))
            models[name] = evaluate_plans(
                ckpt, cfg, args.dataset, trace=trace if view else None, log=logs[-1], resume=args.resume
            )
            roots.append(Path(models[name]["dataset"]))
        reports[task] = plan_report(task, cfg.trials, cfg.mpc, models)
    report = reports[args.task[0]] if len(reports) == 1 else tasks_plan_report(reports)
    paths = write_report(report, args.out, plan_markdown(report), plan_plot(report))
    for log in logs:  # every trial is in the report now
        log.unlink(missing_ok=True)
    if view:
        from vtdata.eval.view import view_plans

        view_plans(traces, roots[0], args.save)
    print(plan_markdown(report))
    print("Wrote " + ", ".join(str(p) for p in paths))
    return 0


def _goal_dataset(candidates: list[Path] | None, task: str) -> Path | None:
    """The one of ``candidates`` recorded for ``task`` (None when none are given: the config says so)."""
    from vtdata.dataset.reader import VtDataset, dataset_for_task
    from vtdata.errors import VtdataError

    if not candidates:
        return None
    if (root := dataset_for_task(candidates, task)) is not None:
        return root
    found = ", ".join(f"{r} ({VtDataset(r).task})" for r in candidates)
    raise VtdataError(f"no --goal-dataset was recorded for task {task!r}: {found}")
