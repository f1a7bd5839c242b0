"""LeRobot policies run in vtdata's simulator, reported as vtdata reports planners.

Each policy (a ``pretrained_model`` folder written by ``lerobot-train``) is loaded through LeRobot's own
factory with its pre/post-processors, and rolled out by LeRobot's ``eval_policy`` in a vector env of the
``vtdata`` env plugin (``lerobot_env_vtdata``), from seeds ``seed .. seed + episodes - 1`` (kept apart from
the recording seeds); the report has each policy's success rate with its Wilson 95 % interval, episode
lengths, the per-seed outcomes and an exact McNemar test between every two policies over the same seeds.
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vtdata.errors import VtdataError
from vtdata.eval.report import markdown_table, mcnemar, wilson_interval, write_report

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
        videos: Save this many episodes of each policy as scene-camera videos (LeRobot's eval videos), in
            OUT's folder under videos/<policy>/.
        out: Report file (JSON; .md and .png beside it).
    """

    task: str = "push"
    policy: list[Path] = field(default_factory=list)
    episodes: int = 10
    seed: int = 20_000
    episode_length: int = 360
    workers: int = 1
    videos: int = 0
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
        if min(self.episodes, self.episode_length, self.workers) < 1 or self.seed < 0 or self.videos < 0:
            raise VtdataError("episodes, episode_length and workers must be >= 1, seed and videos >= 0")
        self.policy = [Path(p) for p in self.policy]
        self.out = Path(self.out)


def _name(path: Path) -> str:
    """A policy's name in the report: its run folder (``RUN/checkpoints/last/pretrained_model`` -> RUN)."""
    parts = path.resolve().parts
    return parts[-4] if len(parts) >= 4 and parts[-3] == "checkpoints" else path.resolve().name


def touch_in_state(policy_cfg: Any, path: Path) -> bool:
    """Whether the policy's ``observation.state`` carries the tactile force after the robot state (a
    ``touch="state"`` dataset of :func:`vtdata.dataset.derive.policy_dataset`), from its size."""
    from vtdata.dataset import schema

    feature = (policy_cfg.input_features or {}).get(schema.STATE_KEY)
    if feature is None:
        return False
    size, robot = int(feature.shape[0]), len(schema.state_names())
    touch = 3 * len(schema.FINGERS)
    if size not in (robot, robot + touch):
        raise VtdataError(
            f"{path}: observation.state has {size} values; a vtdata policy's has {robot} (the robot) or "
            f"{robot + touch} (the robot, then the tactile force)"
        )
    return size == robot + touch


def evaluate_policy(cfg: PolicyEvalConfig, path: Path, videos_dir: Path | None = None) -> dict:
    """One policy's rollouts: success rate, interval, lengths and per-seed outcomes (``cfg.videos`` of
    them saved as videos in ``videos_dir``)."""
    import torch
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.envs.configs import EnvConfig
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from lerobot.scripts.lerobot_eval import eval_policy
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    policy_cfg = PreTrainedConfig.from_pretrained(path)
    env_cfg = EnvConfig.get_choice_class("vtdata")(
        task=cfg.task, episode_length=cfg.episode_length, touch_in_state=touch_in_state(policy_cfg, path)
    )
    envs = env_cfg.create_envs(n_envs=cfg.workers, use_async_envs=cfg.workers > 1)["vtdata"][0]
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
            info = eval_policy(
                envs, policy, env_pre, env_post, pre, post, cfg.episodes, start_seed=cfg.seed,
                max_episodes_rendered=cfg.videos if videos_dir is not None else 0, videos_dir=videos_dir,
            )  # fmt: skip
        lengths: dict[int, int] = {}
        for one in envs.get_attr("episode_lengths"):  # each env's seeded episodes (VtdataEnv)
            lengths.update(one)
    finally:
        envs.close()
    rows = [
        {"seed": int(e["seed"]), "success": bool(e["success"]), "sum_reward": float(e["sum_reward"]),
         "length": lengths.get(int(e["seed"]), cfg.episode_length)}
        for e in info["per_episode"]
    ][: cfg.episodes]  # fmt: skip
    successes = sum(1 for r in rows if r["success"])
    won = [r["length"] for r in rows if r["success"]]
    return {
        "policy": str(path),
        "successes": successes,
        "success_rate": successes / len(rows),
        "ci95": wilson_interval(successes, len(rows)),
        "mean_length": sum(r["length"] for r in rows) / len(rows),
        "mean_success_length": sum(won) / len(won) if won else None,
        "videos": sorted(str(p) for p in videos_dir.glob("*.mp4")) if videos_dir is not None else [],
        "per_episode": rows,
    }


def evaluate_policies(cfg: PolicyEvalConfig) -> dict:
    """Every policy of ``cfg`` over the same seeds; writes ``cfg.out`` and its Markdown table."""
    names = [_name(p) for p in cfg.policy]
    if len(set(names)) < len(names):  # checkpoints of one run: name each by its step folder too
        names = [f"{n}/{p.absolute().parts[-2]}" for n, p in zip(names, cfg.policy, strict=True)]
    models = {
        name: evaluate_policy(cfg, p, cfg.out.parent / "videos" / name.replace("/", "_") if cfg.videos else None)
        for name, p in zip(names, cfg.policy, strict=True)
    }
    paired = {
        f"{a} vs {b}": mcnemar([r["success"] for r in models[a]["per_episode"]], [r["success"] for r in models[b]["per_episode"]])
        for a, b in itertools.combinations(models, 2)
    }  # fmt: skip
    report = {"task": cfg.task, "episodes": cfg.episodes, "seed": cfg.seed, "models": models, "paired": paired}
    write_report(report, cfg.out, policy_markdown(report), policy_plot(report))
    return report


def policy_markdown(report: dict) -> str:
    """The report's tables: per policy (success rate, interval, episode lengths), per seed, paired tests."""
    models, n = report["models"], report["episodes"]
    rows = []
    for name, m in models.items():
        lo, hi = m["ci95"]
        won = m["mean_success_length"]
        rows.append([name, f"{m['successes']}/{n}", f"{m['success_rate']:.2f} [{lo:.2f}, {hi:.2f}]",
                     f"{m['mean_length']:.0f}", f"{won:.0f}" if won is not None else "-"])  # fmt: skip
    text = f"# eval-policy: {report['task']}\n\n" + markdown_table(
        ["policy", "successes", "success rate [95% CI]", "mean length [steps]", "mean length of successes"], rows
    )
    seeds = [r["seed"] for r in next(iter(models.values()))["per_episode"]]
    per_seed = [
        [str(s), *(("yes" if m["per_episode"][k]["success"] else "no") + f" ({m['per_episode'][k]['length']})"
                   for m in models.values())]
        for k, s in enumerate(seeds)
    ]  # fmt: skip
    text += "\n" + markdown_table(["seed", *(f"{name} (steps)" for name in models)], per_seed)
    if report["paired"]:
        text += "\n" + markdown_table(
            ["pair", "only the first succeeds", "only the second", "McNemar p"],
            [[pair, str(t["only_a"]), str(t["only_b"]), f"{t['p']:.3f}"] for pair, t in report["paired"].items()],
        )
    return text


def policy_plot(report: dict) -> tuple:
    """Success-rate bars with their intervals, for :func:`vtdata.eval.report.bar_plot`."""
    models = report["models"]
    return (list(models), [m["success_rate"] for m in models.values()], [tuple(m["ci95"]) for m in models.values()],
            f"{report['task']}: success rate over {report['episodes']} episodes", 1.0)  # fmt: skip
