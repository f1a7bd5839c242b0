"""Does touch help a policy? The same small LeRobot ACT policy trained with and without the tactile input.

One recording of a contact-rich task is cut by LeRobot's own editing tools into two datasets that differ
only in the tactile force (``vtdata.dataset.derive.policy_dataset``):

- ``touch``: ``observation.state`` with the 12 tactile force values appended (ACT reads no other state
  feature: a separate ``observation.tactile_force`` would reach it and be ignored) +
  ``observation.environment_state``;
- ``no_touch``: ``observation.state`` + ``observation.environment_state``.

(The cameras are dropped from both: a five-camera ACT takes about a minute per step on 2 CPU cores; the
low-dimensional inputs are the first rung.) ``lerobot-train`` trains the same ACT (same steps, batch, seed)
on each, and ``vtdata eval-policy`` runs both over the same seeded episodes in the simulator: success rates
with Wilson 95 % intervals, McNemar's test over the paired seeds.

Every stage skips what is already done, so the study can be stopped and run again::

    python scripts/touch_policy_study.py --out runs/touch_policy --task push --episodes 40 --steps 3000
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import subprocess
import sys
import time
from pathlib import Path

logger = logging.getLogger("touch_policy_study")

VARIANTS = {"touch": "state", "no_touch": "none"}  # where the tactile force goes (policy_dataset's touch)
STAGES = ("record", "derive", "train", "eval")


def variant_root(out: Path, name: str) -> Path:
    """A variant's dataset folder."""
    return out / f"data_{name}"


def policy_path(out: Path, name: str) -> Path:
    """A variant's trained policy (lerobot-train's last checkpoint)."""
    return out / f"act_{name}" / "checkpoints" / "last" / "pretrained_model"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/touch_policy"), help="study folder")
    p.add_argument("--task", default="push", help="task registry name (vtdata tasks)")
    p.add_argument("--episodes", type=int, default=40, help="demonstrations recorded (successful mode only)")
    p.add_argument("--steps", type=int, default=3000, help="lerobot-train steps per policy")
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=1e-4, help="ACT's optimizer learning rate")
    p.add_argument("--chunk-size", type=int, default=30, help="ACT action chunk [steps at 30 Hz]")
    p.add_argument("--n-action-steps", type=int, default=10, help="actions executed per chunk")
    p.add_argument("--dim-model", type=int, default=128, help="ACT transformer width")
    p.add_argument("--seed", type=int, default=1000, help="training seed (the same for both policies)")
    p.add_argument("--eval-episodes", type=int, default=20, help="evaluation episodes per policy (seeds 20000..)")
    p.add_argument("--workers", type=int, default=2, help="processes recording / envs evaluating at once")
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES, help="stages to run (in order)")
    args = p.parse_args(argv)
    if min(args.episodes, args.steps, args.batch_size, args.eval_episodes, args.workers) < 1:
        p.error("--episodes, --steps, --batch-size, --eval-episodes and --workers must be >= 1")
    return args


def record_stage(args: argparse.Namespace) -> Path:
    from vtdata.collect.record import RecordConfig, record
    from vtdata.dataset.reader import VtDataset

    data = args.out / "data"
    have = VtDataset(data).total_episodes if (data / "meta/info.json").is_file() else 0
    if have < args.episodes:
        cfg = RecordConfig(task=args.task, episodes=args.episodes - have, out=data, failure_rate=0.0,
                           exist="resume" if have else "error", workers=args.workers)  # fmt: skip
        record(cfg)
    logger.info("record: %s has %d episodes", data, VtDataset(data).total_episodes)
    return data


def derive_stage(args: argparse.Namespace, data: Path) -> dict[str, Path]:
    """Each variant's dataset: the recording without the cameras, the tactile force as VARIANTS says."""
    from vtdata.dataset.derive import policy_dataset
    from vtdata.dataset.reader import VtDataset

    episodes = VtDataset(data).total_episodes
    roots = {}
    for name, touch in VARIANTS.items():
        root = variant_root(args.out, name)
        roots[name] = root
        info = root / "meta/info.json"
        if info.is_file() and json.loads(info.read_text())["total_episodes"] == episodes:
            continue
        shutil.rmtree(root, ignore_errors=True)
        policy_dataset(data, root, cameras=False, touch=touch)
        logger.info("derive: %s (no cameras, touch: %s)", root, touch)
    return roots


def train_stage(args: argparse.Namespace, roots: dict[str, Path]) -> dict[str, Path]:
    binary = Path(sys.executable).parent / "lerobot-train"
    policies = {}
    for name, root in roots.items():
        run = args.out / f"act_{name}"
        policies[name] = policy_path(args.out, name)
        if (policies[name] / "config.json").is_file():
            continue
        shutil.rmtree(run, ignore_errors=True)
        command = [
            str(binary), f"--dataset.repo_id=vtdata/{name}", f"--dataset.root={root}", "--policy.type=act",
            "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.pretrained_backbone_weights=null",
            f"--policy.chunk_size={args.chunk_size}", f"--policy.n_action_steps={args.n_action_steps}",
            f"--policy.dim_model={args.dim_model}", f"--policy.dim_feedforward={4 * args.dim_model}",
            f"--policy.optimizer_lr={args.lr}", f"--steps={args.steps}", f"--batch_size={args.batch_size}",
            f"--seed={args.seed}", f"--output_dir={run}", "--wandb.enable=false", f"--save_freq={args.steps}",
            "--num_workers=0", f"--log_freq={max(args.steps // 20, 1)}",
        ]  # fmt: skip
        logger.info("train: %s", " ".join(command))
        start = time.perf_counter()
        with (args.out / f"train_{name}.log").open("w") as log:
            subprocess.run(command, check=True, stdout=log, stderr=subprocess.STDOUT)
        logger.info("train: %s in %.0f s", run, time.perf_counter() - start)
    return policies


def eval_stage(args: argparse.Namespace, policies: dict[str, Path]) -> dict:
    from vtdata.eval.policy import PolicyEvalConfig, evaluate_policies

    out = args.out / "report.json"
    cfg = PolicyEvalConfig(task=args.task, policy=list(policies.values()), episodes=args.eval_episodes,
                           workers=args.workers, out=out)  # fmt: skip
    return evaluate_policies(cfg)


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "study.json").write_text(json.dumps({k: str(v) for k, v in vars(args).items()}, indent=2))
    start = time.perf_counter()
    data = args.out / "data"
    roots = {name: variant_root(args.out, name) for name in VARIANTS}
    policies = {name: policy_path(args.out, name) for name in VARIANTS}
    if "record" in args.stages:
        data = record_stage(args)
    if "derive" in args.stages:
        roots = derive_stage(args, data)
    if "train" in args.stages:
        policies = train_stage(args, roots)
    if "eval" in args.stages:
        report = eval_stage(args, policies)
        for name, m in report["models"].items():
            lo, hi = m["ci95"]
            logger.info("%s: %d/%d [%.2f, %.2f]", name, m["successes"], report["episodes"], lo, hi)
        logger.info("report: %s", (args.out / "report.md").resolve())
    logger.info("study stages %s took %.0f s", ", ".join(args.stages), time.perf_counter() - start)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
