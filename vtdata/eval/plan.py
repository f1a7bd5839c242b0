"""Planning in the simulator: CEM in the world model's imagination, executed through the IK controller.

Per trial: the task is reset from a seed; the goal image is the task's goal state for that seed (the
scripted demonstrator's last frame) or a recorded successful episode's last frame; the planner
encodes the current frame, plans ``H`` steps towards the goal latent and runs them open-loop (or, in
MPC mode, runs one step and replans); a failed attempt is retried with a fresh context, up to
``attempts`` times. Success is the task's own predicate at the end of an attempt.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from teleop import demos
from teleop.env import Frame, SimEnv
from teleop.errors import InvalidName
from teleop.tasks import names as task_names
from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtdata.eval.observe import LiveEncoder, checkpoint_dataset, checkpoint_datasets
from vtwm.cem import PLAN_DIM, ActionScale, CEMConfig, CEMResult, cem, latent_goal_cost
from vtwm.model import WorldModel

logger = logging.getLogger(__name__)

GOALS = ("demo", "dataset")


@dataclass
class PlanEvalConfig:
    """What ``vtdata eval-plan`` does.

    Attributes:
        task: Task registry name.
        trials: Initial states (seeds ``seed .. seed + trials - 1``).
        attempts: Plans per trial, each from a fresh context, until the task succeeds.
        mpc: Replan after every executed 6 Hz step (receding horizon) instead of open loop.
        seed: First trial seed (keep it apart from the training episodes' seeds).
        goal: Goal images: demo (the demonstrator's last frame from the same initial state) or dataset
            (the last frames of successful episodes of goal_dataset).
        goal_dataset: Recorded episodes for goal dataset (held out from training).
        max_demo_seconds: Longest demonstration run for a goal image [s].
        exact_rollout: Rerun the model over the whole window at every imagined step instead of the
            cached rollout (same results within the context, a sliding window beyond; ~5x slower).
        cem: Planner settings.
    """

    task: str = "push"
    trials: int = 10
    attempts: int = 3
    mpc: bool = False
    seed: int = 10_000
    goal: str = field(default="demo", metadata={"choices": GOALS})
    goal_dataset: Path | None = None
    max_demo_seconds: float = 12.0
    exact_rollout: bool = False
    cem: CEMConfig = field(default_factory=CEMConfig)

    def __post_init__(self) -> None:
        if self.task not in task_names():
            raise InvalidName("task", self.task, task_names())
        if self.trials < 1 or self.attempts < 1:
            raise VtdataError(f"trials and attempts must be >= 1, got {self.trials} and {self.attempts}")
        if self.seed < 0 or not self.max_demo_seconds > 0:
            raise VtdataError(f"need seed >= 0 and max_demo_seconds > 0, got {self.seed} and {self.max_demo_seconds}")
        if self.goal not in GOALS:
            raise VtdataError(f"Unknown goal source {self.goal!r}. Available: {', '.join(GOALS)}")
        if self.goal == "dataset" and self.goal_dataset is None:
            raise VtdataError("goal='dataset' needs goal_dataset (a dataset with successful episodes of the task)")


class Planner:
    """The world model plus CEM: plans from the current 6 Hz context towards a goal latent.

    Args:
        model: Trained world model (eval mode).
        scale: Plan units -> dataset action chunks.
        config: CEM settings (its horizon is the longest plan).
        cached: Roll out with the key/value cache (see :meth:`vtwm.model.WorldModel.rollout`).
    """

    def __init__(self, model: WorldModel, scale: ActionScale, config: CEMConfig, cached: bool = True) -> None:
        self.model, self.scale, self.config, self.cached = model, scale, config, cached

    def plan(
        self,
        vision: torch.Tensor,
        tactile: torch.Tensor | None,
        past: torch.Tensor,
        goal: torch.Tensor,
        horizon: int,
        seed: int,
    ) -> CEMResult:
        """Best plan ``(horizon, 7)`` from context latents ``(C, ...)`` and the ``C - 1`` action chunks
        ``past (C-1, A, 8)`` executed between them."""

        def rollout(chunks: torch.Tensor) -> torch.Tensor:  # (P, H, A, 8) -> (P, H, Sv, Dv)
            actions = torch.cat([past[None].expand(chunks.shape[0], -1, -1, -1), chunks], dim=1)
            return self.model.rollout(vision, actions, tactile, cached=self.cached)[0]

        cfg = dataclasses.replace(self.config, horizon=horizon, seed=seed)
        return cem(latent_goal_cost(rollout, goal, self.scale), PLAN_DIM, cfg)

    def imagine(
        self, vision: torch.Tensor, tactile: torch.Tensor | None, past: torch.Tensor, plan: torch.Tensor
    ) -> torch.Tensor:
        """Imagined vision latents ``(H, Sv, Dv)`` of one plan ``(H, 7)`` from the same context."""
        actions = torch.cat([past, self.scale.to_chunks(plan)])[None]
        return self.model.rollout(vision, actions, tactile, cached=self.cached)[0][0]


class _Context:
    """The last ``size`` 6 Hz latents and the action chunks between them."""

    def __init__(self, size: int, chunk_len: int) -> None:
        self.size, self.chunk_len = size, chunk_len
        self.vision: list[torch.Tensor] = []
        self.tactile: list[torch.Tensor | None] = []
        self.chunks: list[torch.Tensor] = []

    def add(self, latents: tuple[torch.Tensor, torch.Tensor | None], chunk: torch.Tensor | None) -> None:
        if chunk is not None:
            self.chunks.append(chunk)
        self.vision.append(latents[0])
        self.tactile.append(latents[1])
        self.vision, self.tactile = self.vision[-self.size :], self.tactile[-self.size :]
        self.chunks = self.chunks[-(self.size - 1) :] if self.size > 1 else []

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor]:
        vision = torch.stack(self.vision)
        present = [t for t in self.tactile if t is not None]
        tactile = torch.stack(present) if len(present) == len(self.tactile) else None
        past = torch.stack(self.chunks) if self.chunks else torch.zeros(0, self.chunk_len, 8)
        return vision, tactile, past


def goal_image(env: SimEnv, cfg: PlanEvalConfig, seed: int, trial: int, goals: list[np.ndarray]) -> np.ndarray:
    """The goal scene image of one trial."""
    if cfg.goal == "dataset":
        return goals[trial % len(goals)]
    from vtdata.collect.record import run_episode

    demo = demos.load(cfg.task, "success", env.config.ctrl_dt, seed=seed)
    last = run_episode(env, demo, seed, round(cfg.max_demo_seconds / env.config.ctrl_dt), None)
    if not last.success:
        logger.warning("the demonstrator did not succeed from seed %d; its last frame is the goal anyway", seed)
    assert last.scene is not None
    return last.scene


def dataset_goals(root: Path, task: str) -> list[np.ndarray]:
    """Last scene frames of the successful ``task`` episodes in a dataset."""
    ds = VtDataset(root)
    if ds.task != task:
        raise VtdataError(f"goal dataset {root} was recorded for task {ds.task!r}, not {task!r}")
    goals = []
    for e in range(ds.total_episodes):
        episode = ds.episode(e, [schema.SCENE_KEY])
        if bool(np.asarray(episode.columns[schema.SUCCESS_KEY][-1]).reshape(-1)[0]):
            goals.append(episode.videos[schema.SCENE_KEY][-1])
    if not goals:
        raise VtdataError(f"{root} has no successful episode to take a goal image from")
    return goals


def run_trial(
    env: SimEnv,
    encoder: LiveEncoder,
    planner: Planner,
    goal: torch.Tensor,
    seed: int,
    cfg: PlanEvalConfig,
    trace: list[dict] | None = None,
) -> dict:
    """One trial from ``seed``: up to ``cfg.attempts`` plans, each executed in the simulator.

    With ``trace``, appends the first plan's imagined vision latents and the real ones of the 6 Hz
    steps it executed (to look at them side by side)."""
    horizon, chunk = cfg.cem.horizon, planner.scale.chunk
    frame: Frame = env.reset(seed)
    encoder.reset()
    latents = encoder.encode(frame)
    plan_time, plans, costs, attempt = 0.0, 0, [], 0
    for attempt in range(1, cfg.attempts + 1):
        context = _Context(planner.model.config.context, chunk)
        context.add(latents, None)
        left = horizon
        while left > 0:
            t0 = time.perf_counter()
            tensors = context.tensors()
            result = planner.plan(*tensors, goal, left, seed * 1000 + plans)
            plan_time += time.perf_counter() - t0
            if trace is not None and plans == 0:
                trace.append({"seed": seed, "imagined": planner.imagine(*tensors, result.actions), "real": []})
            plans += 1
            costs.append(result.cost)
            run = 1 if cfg.mpc else left
            for step in planner.scale.to_chunks(result.actions[:run]):  # (A, 8) per 6 Hz step
                for action in step:
                    frame = env.step(action.numpy().astype(np.float64))
                    latents = encoder.encode(frame)
                context.add(latents, step)
                if trace is not None and attempt == 1 and len(trace[-1]["real"]) < horizon:
                    trace[-1]["real"].append(latents[0])
            left -= run
        if frame.success:
            break
    return {
        "seed": seed,
        "success": bool(frame.success),
        "attempts": attempt,
        "plans": plans,
        "plan_time_s": plan_time,
        "plan_time_per_plan_s": plan_time / max(plans, 1),
        "final_cost": costs[-1] if costs else None,
    }


def evaluate_plans(
    checkpoint: Path,
    cfg: PlanEvalConfig,
    dataset: Path | list[Path] | None = None,
    progress: bool = True,
    trace: list[dict] | None = None,
) -> dict:
    """Run ``cfg.trials`` trials with one checkpoint; the per-model part of a report (and, into
    ``trace``, each trial's first plan imagined and as executed, in vision latents)."""
    from vtdata.learning.cache import load_caches
    from vtwm.checkpoint import load_model

    model, ckpt = load_model(checkpoint)
    roots = checkpoint_datasets(checkpoint, ckpt, dataset)
    root = checkpoint_dataset(checkpoint, ckpt, dataset, cfg.task)
    trained_on_task = VtDataset(root).task == cfg.task
    if not trained_on_task:
        logger.info("%s was not trained on %s: observing it through %s's encoders", checkpoint, cfg.task, root)
    encoder = LiveEncoder(root, ckpt)
    chunks = np.concatenate(load_caches(roots, use_tactile=False).actions)  # (N, A, 8): all the training data
    scale = ActionScale.from_chunks(chunks)
    planner = Planner(model, scale, cfg.cem, cached=not cfg.exact_rollout)
    env = SimEnv(cfg.task, VtDataset(root).env_config(render_tactile=encoder.use_tactile))
    goals = dataset_goals(cfg.goal_dataset, cfg.task) if cfg.goal_dataset is not None else []
    rows = []
    try:
        for k in tqdm(range(cfg.trials), desc=f"eval-plan {cfg.task}", disable=not progress):
            seed = cfg.seed + k
            goal = encoder.encode_scene(goal_image(env, cfg, seed, k, goals))
            rows.append(run_trial(env, encoder, planner, goal, seed, cfg, trace))
    finally:
        env.close()
    successes = sum(r["success"] for r in rows)
    return {
        "checkpoint": str(checkpoint),
        "use_tactile": encoder.use_tactile,
        "successes": successes,
        "success_rate": successes / len(rows),
        "plan_time_s": float(np.mean([r["plan_time_s"] for r in rows])),  # per trial
        "plan_time_per_plan_s": float(np.mean([r["plan_time_per_plan_s"] for r in rows])),
        "per_trial": rows,
        "action_scale": scale.to_dict(),
        "dataset": str(root),
        "trained_on_task": trained_on_task,
    }
