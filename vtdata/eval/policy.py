"""LeRobot policies run in vtdata's simulator, reported as vtdata reports planners.

Each policy (a ``pretrained_model`` folder written by ``lerobot-train``) is loaded through LeRobot's own
factory with its pre/post-processors, and rolled out by LeRobot's ``eval_policy`` in a vector env of the
``vtdata`` env plugin (``lerobot_env_vtdata``), from seeds ``seed .. seed + episodes - 1`` (kept apart from
the recording seeds); the report has each policy's success rate with its Wilson 95 % interval, episode
lengths, the per-seed outcomes and an exact McNemar test between every two policies over the same seeds.
"""

from __future__ import annotations

import itertools
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

from vtdata.errors import VtdataError
from vtdata.eval.report import mcnemar, wilson_interval

logger = logging.getLogger(__name__)


@dataclass
class PolicyEvalConfig:
    """What ``vtdata eval-policy`` does.

    Attributes:
        task: Task registry name.
        policy: pretrained_model folder(s) from lerobot-train.
        episodes: Episodes per policy (seeds seed .. seed + episodes - 1).
        seed: First seed (apart from the recording seeds).
        episode_length: Steps at 30 Hz before an episode is cut (360 = 12 s).
        workers: Environments stepped at once (an async vector env above 1).
        out: Report file (JSON; .md beside it).
    """

    task: str = "push"
    policy: list[Path] = field(default_factory=list)
    episodes: int = 10
    seed: int = 20_000
    episode_length: int = 360
    workers: int = 1
    out: Path = Path("policy_report.json")

    def __post_init__(self) -> None:
        from teleop.tasks import names

        if self.task not in names():
            raise VtdataError(f"Unknown task {self.task!r}. Available tasks: {', '.join(names())}")
        if not self.policy:
            raise VtdataError("eval-policy needs --policy DIR (a pretrained_model folder from lerobot-train)")
        missing = [str(p) for p in self.policy if not (Path(p) / "config.json").is_file()]
        if missing:
            raise VtdataError(f"not a LeRobot policy folder (no config.json): {', '.join(missing)}")
        if min(self.episodes, self.episode_length, self.workers) < 1 or self.seed < 0:
            raise VtdataError("episodes, episode_length and workers must be >= 1 and seed >= 0")
        self.policy = [Path(p) for p in self.policy]
        self.out = Path(self.out)


def _name(path: Path) -> str:
    """A policy's name in the report: its run folder (``RUN/checkpoints/last/pretrained_model`` -> RUN)."""
    parts = path.resolve().parts
    return parts[-4] if len(parts) >= 4 and parts[-3] == "checkpoints" else path.resolve().name


def evaluate_policy(cfg: PolicyEvalConfig, path: Path) -> dict:
    """One policy's rollouts: success rate, interval, lengths and per-seed outcomes."""
    import torch
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.envs.configs import EnvConfig
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from lerobot.scripts.lerobot_eval import eval_policy
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    env_cfg = EnvConfig.get_choice_class("vtdata")(task=cfg.task, episode_length=cfg.episode_length)
    envs = env_cfg.create_envs(n_envs=cfg.workers, use_async_envs=cfg.workers > 1)["vtdata"][0]
    policy_cfg = PreTrainedConfig.from_pretrained(path)
    policy_cfg.pretrained_path = path
    policy_cfg.device = "cpu"
    policy = make_policy(cfg=policy_cfg, env_cfg=env_cfg)
    policy.eval()
    pre, post = make_pre_post_processors(
        policy_cfg=policy_cfg, pretrained_path=str(path), preprocessor_overrides={"device_processor": {"device": "cpu"}}
    )
    env_pre, env_post = env_cfg.get_env_processors()
    try:
        with torch.no_grad():
            info = eval_policy(envs, policy, env_pre, env_post, pre, post, cfg.episodes, start_seed=cfg.seed)
    finally:
        envs.close()
    rows = [
        {"seed": int(e["seed"]), "success": bool(e["success"]), "sum_reward": float(e["sum_reward"])}
        for e in info["per_episode"]
    ][: cfg.episodes]
    successes = sum(1 for r in rows if r["success"])
    return {
        "policy": str(path),
        "successes": successes,
        "success_rate": successes / len(rows),
        "ci95": wilson_interval(successes, len(rows)),
        "per_episode": rows,
    }


def evaluate_policies(cfg: PolicyEvalConfig) -> dict:
    """Every policy of ``cfg`` over the same seeds; writes ``cfg.out`` and its Markdown table."""
    names = [_name(p) for p in cfg.policy]
    if len(set(names)) < len(names):  # checkpoints of one run: name each by its step folder too
        names = [f"{n}/{p.absolute().parts[-2]}" for n, p in zip(names, cfg.policy, strict=True)]
    models = {name: evaluate_policy(cfg, p) for name, p in zip(names, cfg.policy, strict=True)}
    paired = {
        f"{a} vs {b}": mcnemar([r["success"] for r in models[a]["per_episode"]], [r["success"] for r in models[b]["per_episode"]])
        for a, b in itertools.combinations(models, 2)
    }  # fmt: skip
    report = {"task": cfg.task, "episodes": cfg.episodes, "seed": cfg.seed, "models": models, "paired": paired}
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    cfg.out.write_text(json.dumps(report, indent=2))
    lines = [f"# eval-policy: {cfg.task}", "", "| policy | successes | success rate [95% CI] |", "|---|---|---|"]
    for name, m in models.items():
        lo, hi = m["ci95"]
        lines.append(f"| {name} | {m['successes']}/{cfg.episodes} | {m['success_rate']:.2f} [{lo:.2f}, {hi:.2f}] |")
    seeds = [r["seed"] for r in next(iter(models.values()))["per_episode"]]
    lines += ["", "| seed | " + " | ".join(models) + " |", "|---|" + "---|" * len(models)]
    for k, s in enumerate(seeds):
        lines.append(
            f"| {s} | " + " | ".join("yes" if m["per_episode"][k]["success"] else "no" for m in models.values()) + " |"
        )
    cfg.out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    return report
