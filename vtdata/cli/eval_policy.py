"""``vtdata eval-policy``: LeRobot policies in the vtdata simulator; success rates with 95 % intervals."""

from __future__ import annotations

import argparse
from pathlib import Path

from vtdata.cli.fields import add_fields, from_args
from vtdata.eval.policy import PolicyEvalConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        "Run LeRobot policies (pretrained_model folders from lerobot-train) in the vtdata simulator over the same "
        "seeded episodes; writes OUT (JSON), OUT.md (success rates with Wilson 95 %% intervals, episode lengths, per "
        "seed, McNemar tests) and OUT.png (the success rates with their intervals); --videos N saves N rollouts "
        "of each policy as videos."
    )
    add_fields(parser, PolicyEvalConfig, required=("policy",))
    parser.add_argument(
        "--view", action="store_true", help="show the rollout videos in Rerun (--videos, 4 if not given)"
    )
    parser.add_argument("--save", type=Path, help="write the Rerun view of the rollout videos to this .rrd file")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vtdata.eval.policy import evaluate_policies

    view = args.view or args.save is not None
    cfg = from_args(PolicyEvalConfig, args)
    if view and not cfg.videos:
        cfg.videos = min(cfg.episodes, 4)
    report = evaluate_policies(cfg)
    print(cfg.out.with_suffix(".md").read_text(), end="")
    for name, m in report["models"].items():
        lo, hi = m["ci95"]
        print(f"{name}: {m['successes']}/{cfg.episodes} successful [{lo:.2f}, {hi:.2f}]")
    print(f"Wrote {cfg.out}, {cfg.out.with_suffix('.md')} and {cfg.out.with_suffix('.png')}")
    for name, m in report["models"].items():
        if m["videos"]:
            print(f"{name}: {len(m['videos'])} videos in {Path(m['videos'][0]).parent}")
    if view:
        from vtdata.eval.view import view_policy_rollouts

        shown = view_policy_rollouts(report, args.save)
        print(f"Rerun: {shown} rollout videos" + (f" in {args.save}" if args.save else ""))
    return 0
