"""``vtdata eval-rollouts``: object permanence and causal compliance of imagined rollouts on held-out episodes."""

from __future__ import annotations

import argparse
from pathlib import Path

from vtdata.cli.fields import add_fields, from_args
from vtdata.eval.rollouts import RolloutEvalConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Roll each checkpoint out under the recorded actions of held-out episodes and compare the "
        "imagined objects' image trajectories (read by a linear probe) with the real ones (normalized Fréchet "
        "distance, lower is better); a paired t-test when two checkpoints are given. Writes OUT, OUT.md, OUT.png."
    )
    parser.add_argument("--checkpoint", type=Path, nargs="+", required=True, help="one or more RUN/ckpt.pt")
    parser.add_argument(
        "--dataset", type=Path, nargs="+", help="the training dataset(s) (default: those the checkpoint names)"
    )
    parser.add_argument("--out", type=Path, default=Path("rollouts.json"), help="report file (default rollouts.json)")
    add_fields(parser, RolloutEvalConfig)
    parser.add_argument("--view", action="store_true", help="log imagined vs real rollouts to Rerun")
    parser.add_argument("--save", type=Path, help="with --view: write the recording to this .rrd file")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.eval.report import by_task, model_names, write_report
    from vtdata.eval.rollouts import METRICS, evaluate_rollouts, rollout_markdown

    cfg = from_args(RolloutEvalConfig, args)
    names = model_names(args.checkpoint)
    report = evaluate_rollouts(args.checkpoint, names, args.dataset, cfg)
    per_task = by_task(report)
    bars = [(t, m, n) for t in per_task for m in METRICS for n in names]
    several = len(per_task) > 1
    labels = [(f"{str(t)[:5]}/" if several else "") + f"{n}:{m.split('_')[0][:6]}" for t, m, n in bars]
    values = [per_task[t][m][n]["mean"] for t, m, n in bars]
    spread = [
        (v - per_task[t][m][n]["std"], v + per_task[t][m][n]["std"]) for (t, m, n), v in zip(bars, values, strict=True)
    ]
    top = max([hi for _, hi in spread if hi == hi] + [1e-3])
    md = rollout_markdown(report)
    paths = write_report(report, args.out, md, (labels, values, spread, "normalized Frechet (mean ± std)", top))
    if args.view or args.save:
        from vtdata.eval.view import view_rollouts

        view_rollouts(args.checkpoint, names, report, cfg, args.save)
    print(md)
    print("Wrote " + ", ".join(str(p) for p in paths))
    return 0
