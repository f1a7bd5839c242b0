"""Planning in the simulator: CEM towards goal images, executed through the IK controller.

Per trial, the task's scripted demonstrator runs from the trial's seed and gives the planning episode
(:mod:`teleop.demos.milestones`). With ``protocol="paper"`` (VT-WM's) the trial starts where the task
says (the reset, or the demonstrator's state as a phase begins: above the button, plate in grasp)
and plans through its subgoals (the demonstrator's frames as named phases end); with ``"final"`` it
starts from the reset with the demonstrator's last frame as the one goal. Each subgoal gets up to
``attempts`` CEM calls of ``H`` steps, each executed open loop (or, with ``mpc``, one step at a time)
from a fresh context; the next subgoal starts once it is reached (wrist within 3 cm and every object
within 2 cm of the demonstrator's state there) or the calls are spent. Success is the task's own
predicate at the end.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from tqdm import tqdm

from teleop.demos.milestones import Demonstration, demonstrate
from teleop.env import Frame, SimEnv, SimState
from teleop.errors import InvalidName
from teleop.tasks import names as task_names
from teleop.tasks.base import PlanningEpisode
from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtdata.eval.observe import LiveEncoder, checkpoint_dataset, checkpoint_datasets
from vtdata.eval.planners import (
    COSTS,
    REFERENCES,
    CopyLastPlanner,
    Goal,
    Observation,
    OraclePlanner,
    Planner,
    RandomPlanner,
    WorldModelPlanner,
    reached,
    state_distance,
)
from vtwm.cem import ActionScale, CEMConfig

if TYPE_CHECKING:
    from vtdata.eval.trial_log import TrialLog

logger = logging.getLogger(__name__)

GOALS = ("demo", "dataset")
PROTOCOLS = ("paper", "final")


@dataclass
class PlanEvalConfig:
    """What ``vtdata eval-plan`` does.

    Attributes:
        task: Task registry name.
        trials: Initial states (seeds ``seed .. seed + trials - 1``).
        attempts: CEM calls per subgoal (each from a fresh context), until it is reached.
        mpc: Replan after every executed 6 Hz step (receding horizon) instead of open loop.
        seed: First trial seed (keep it apart from the training episodes' seeds).
        protocol: paper (the task's start and subgoals, from the demonstrator of the same seed) or final
            (from the reset to the demonstrator's last frame).
        goal: Goal images: demo (the demonstrator's frames from the same initial state) or dataset (the
            frames of successful episodes of goal_dataset at the same phases).
        goal_dataset: Recorded episodes for goal dataset (held out from training).
        cost: latent (L2 of the vision latents, what a world model can score) or privileged (the wrist's and
            objects' distance to the goal state: the oracle only).
        max_demo_seconds: Longest demonstration run for the goals [s].
        subgoal_every: Also take an intermediate subgoal from the demonstrator whenever this long has passed
            since the start or the previous subgoal [s] (0: the protocol's subgoals only, the paper's way).
        exact_rollout: Rerun the model over the whole window at every imagined step instead of the
            cached rollout (same results within the context, a sliding window beyond; ~5x slower).
        threads: Physics threads of the oracle planner.
        workers: Processes running trials at once (each one thread); the rows are those of one process.
        cem: Planner settings.
    """

    task: str = "push"
    trials: int = 10
    attempts: int = 3
    mpc: bool = False
    seed: int = 10_000
    protocol: str = field(default="paper", metadata={"choices": PROTOCOLS})
    goal: str = field(default="demo", metadata={"choices": GOALS})
    goal_dataset: Path | None = None
    cost: str = field(default="latent", metadata={"choices": COSTS})
    max_demo_seconds: float = 40.0
    subgoal_every: float = 0.0
    exact_rollout: bool = False
    threads: int = 1
    workers: int = 1
    cem: CEMConfig = field(default_factory=CEMConfig)

    def __post_init__(self) -> None:
        if self.task not in task_names():
            raise InvalidName("task", self.task, task_names())
        if not self.subgoal_every >= 0:
            raise VtdataError(f"--subgoal-every must be >= 0 [s], got {self.subgoal_every}")
        if self.subgoal_every and self.goal != "demo":
            raise VtdataError("--subgoal-every takes subgoals from the demonstrator: it needs --goal demo")
        if self.workers < 1 or self.threads < 1:
            raise VtdataError(f"workers and threads must be >= 1, got {self.workers} and {self.threads}")
        if self.trials < 1 or self.attempts < 1:
            raise VtdataError(f"trials and attempts must be >= 1, got {self.trials} and {self.attempts}")
        if self.seed < 0 or not self.max_demo_seconds > 0:
            raise VtdataError(f"need seed >= 0 and max_demo_seconds > 0, got {self.seed} and {self.max_demo_seconds}")
        for name, value, valid in (("goal", self.goal, GOALS), ("protocol", self.protocol, PROTOCOLS), ("cost", self.cost, COSTS)):  # fmt: skip
            if value not in valid:
                raise VtdataError(f"Unknown {name} {value!r}. Available: {', '.join(valid)}")
        if self.goal == "dataset" and self.goal_dataset is None:
            raise VtdataError("goal='dataset' needs goal_dataset (a dataset with successful episodes of the task)")


def planning_episode(env: SimEnv, protocol: str) -> PlanningEpisode:
    """The task's own planning episode (``paper``), or reset -> last frame (``final``)."""
    return env.task.planning if protocol == "paper" else PlanningEpisode()


def setup_trial(env: SimEnv, cfg: PlanEvalConfig, seed: int) -> Demonstration:
    """The demonstrator run from ``seed`` under the protocol's planning episode."""
    task = env.task
    declared = task.planning
    task.planning = planning_episode(env, cfg.protocol)  # (class attribute shadowed for this run only)
    try:
        every = round(cfg.subgoal_every / env.config.ctrl_dt)
        demo = demonstrate(env, seed, round(cfg.max_demo_seconds / env.config.ctrl_dt), every=every)
    finally:
        task.planning = declared
    if not demo.success:
        logger.warning("the demonstrator did not succeed from seed %d; its frames are the goals anyway", seed)
    return demo


def dataset_goals(root: Path, task: str, phases: tuple[str, ...] = ("done",)) -> list[list[np.ndarray]]:
    """Per successful ``task`` episode of a dataset, its scene frame as each of ``phases`` ends (``done``:
    the last frame)."""
    ds = VtDataset(root)
    if ds.task != task:
        raise VtdataError(f"goal dataset {root} was recorded for task {ds.task!r}, not {task!r}")
    goals = []
    for e in range(ds.total_episodes):
        episode = ds.episode(e, [schema.SCENE_KEY])
        if not bool(np.asarray(episode.columns[schema.SUCCESS_KEY][-1]).reshape(-1)[0]):
            continue
        frames = episode.videos[schema.SCENE_KEY]
        marks = list(episode.columns.get(schema.PHASE_KEY, []))
        picked = []
        for phase in phases:
            ends = [i + 1 for i in range(len(marks) - 1) if marks[i] == phase and marks[i + 1] != phase]
            picked.append(frames[min(ends[0], len(frames) - 1)] if ends and phase != "done" else frames[-1])
        goals.append(picked)
    if not goals:
        raise VtdataError(f"{root} has no successful episode to take a goal image from")
    return goals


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

    def observation(self, sim: SimState | None = None) -> Observation:
        vision = torch.stack(self.vision)
        present = [t for t in self.tactile if t is not None]
        tactile = torch.stack(present) if present and len(present) == len(self.tactile) else None
        past = torch.stack(self.chunks) if self.chunks else torch.zeros(0, self.chunk_len, 8)
        return Observation(vision, tactile, past, sim)


def run_trial(
    env: SimEnv,
    encoder: LiveEncoder,
    planner: Planner,
    seed: int,
    cfg: PlanEvalConfig,
    goal_images: list[np.ndarray] | None = None,
    trace: list[dict] | None = None,
) -> dict:
    """One trial from ``seed`` through its subgoals, each with up to ``cfg.attempts`` CEM calls.

    With ``trace``, appends the first plan's imagined vision latents and the real ones of the 6 Hz
    steps it executed (to look at them side by side)."""
    demo = setup_trial(env, cfg, seed)
    horizon, chunk = cfg.cem.horizon, planner.scale.chunk
    frame: Frame = env.restore(demo.start.state)  # type: ignore[assignment]
    encoder.reset()
    latents = encoder.encode(frame)
    plan_time, plans, rows = 0.0, 0, []
    for k, milestone in enumerate(demo.subgoals):
        image = goal_images[k] if goal_images is not None else milestone.frame.scene
        assert image is not None
        goal = Goal.of_frame(encoder.encode_scene(image), milestone.frame)
        cost, calls = float("nan"), 0
        for calls in range(1, cfg.attempts + 1):
            context = _Context(planner.context, chunk)
            context.add(latents, None)
            left = horizon
            while left > 0:
                t0 = time.perf_counter()
                obs = context.observation(env.snapshot() if isinstance(planner, OraclePlanner) else None)
                result = planner.plan(obs, goal, left, seed * 1000 + plans)
                plan_time += time.perf_counter() - t0
                if trace is not None and plans == 0:
                    imagined = planner.imagine(obs, result.actions)
                    if imagined is not None:
                        trace.append({"seed": seed, "imagined": imagined, "real": []})
                plans += 1
                cost = result.cost
                run = 1 if cfg.mpc else left
                for step in planner.scale.to_chunks(result.actions[:run]):  # (A, 8) per 6 Hz step
                    for action in step:
                        frame = env.step(action.numpy().astype(np.float64))
                        latents = encoder.encode(frame)
                    context.add(latents, step)
                    if (
                        trace
                        and trace[-1]["seed"] == seed
                        and k == 0
                        and calls == 1
                        and len(trace[-1]["real"]) < horizon
                    ):
                        trace[-1]["real"].append(latents[0])
                left -= run
            if reached(frame, goal):
                break
        rows.append(
            {
                "phase": milestone.phase,
                "reached": reached(frame, goal),
                "calls": calls,
                "final_cost": cost,
                "final_distance_m": state_distance(frame.wrist_pos, frame.env_state, goal),
            }
        )
    return {
        "seed": seed,
        "success": bool(frame.success),
        "demo_success": demo.success,
        "start": demo.start.phase,
        "subgoals": rows,
        "subgoals_reached": sum(r["reached"] for r in rows),
        "plans": plans,
        "plan_time_s": plan_time,
        "plan_time_per_plan_s": plan_time / max(plans, 1),
        "final_cost": rows[-1]["final_cost"] if rows else None,
    }


def make_planner(spec: str, cfg: PlanEvalConfig, root: Path, scale: ActionScale, ckpt_model: object = None) -> Planner:
    """The planner ``spec`` names: a loaded checkpoint's model, ``oracle``, ``copy-last`` or ``random``."""
    if spec == "oracle":
        from vtdata.learning.cache import cache_specs
        from vtdata.learning.encoders import scene_encoder

        ds = VtDataset(root)
        encoder = scene_encoder(ds, cache_specs(root)["vision"])
        return OraclePlanner(cfg.task, ds.env_config(), encoder, scale, cfg.cem, cfg.cost, cfg.threads)
    if cfg.cost != "latent":
        raise VtdataError(f"--cost {cfg.cost} reads the true state: only the oracle can plan with it, not {spec}")
    if spec == "copy-last":
        return CopyLastPlanner(scale, cfg.cem)
    if spec == "random":
        return RandomPlanner(scale, cfg.cem)
    assert ckpt_model is not None
    return WorldModelPlanner(ckpt_model, scale, cfg.cem, cached=not cfg.exact_rollout)  # type: ignore[arg-type]


def evaluate_plans(
    checkpoint: Path | str,
    cfg: PlanEvalConfig,
    dataset: Path | list[Path] | None = None,
    progress: bool = True,
    trace: list[dict] | None = None,
    log: Path | None = None,
    resume: bool = True,
) -> dict:
    """Run ``cfg.trials`` trials with one checkpoint (or a reference planner: ``oracle``, ``copy-last``,
    ``random``, observed through ``dataset``'s encoders); the per-model part of a report.

    With ``cfg.workers`` > 1 the trials run in that many processes (each trial depends only on its
    seed, so the rows are those of one process; only the timings differ). With ``log``, each trial is
    kept there as it finishes (:class:`~vtdata.eval.trial_log.TrialLog`) and, with ``resume``, the
    trials already there are not run again: a killed evaluation continues where it stopped."""
    import dataclasses

    from vtdata.eval.trial_log import TrialLog, identity

    spec = str(checkpoint)
    t0 = time.perf_counter()
    ident = identity(spec, {**dataclasses.asdict(cfg), "dataset": dataset})
    trials = TrialLog(log, ident, resume) if log is not None else _MemoryLog()
    todo = [k for k in range(cfg.trials) if k not in trials.rows]
    if todo and cfg.workers > 1 and len(todo) > 1:
        if trace is not None:
            raise VtdataError("--view logs the trials of one process; drop it or use --workers 1")
        _parallel_trials(spec, cfg, dataset, todo, trials, progress)
    elif todo:
        _run_trials(spec, cfg, dataset, todo, progress, trace, trials.add)
    rows = [trials.rows[k] for k in range(cfg.trials)]
    about = trials.about
    assert about is not None
    successes = sum(r["success"] for r in rows)
    subgoals = [s for r in rows for s in r["subgoals"]]
    return {
        "checkpoint": spec,
        "planner": about["planner"],
        "use_tactile": about["use_tactile"],
        "successes": successes,
        "success_rate": successes / len(rows),
        "subgoal_rate": sum(s["reached"] for s in subgoals) / max(len(subgoals), 1),
        "plan_time_s": float(np.mean([r["plan_time_s"] for r in rows])),  # per trial
        "plan_time_per_plan_s": float(np.mean([r["plan_time_per_plan_s"] for r in rows])),
        "wall_s": time.perf_counter() - t0,
        "workers": cfg.workers,
        "per_trial": rows,
        "action_scale": about["action_scale"],
        "dataset": about["dataset"],
        "trained_on_task": about["trained_on_task"],
        "protocol": cfg.protocol,
        "cost": cfg.cost,
    }


class _MemoryLog:
    """The finished trials of an evaluation without a log file."""

    def __init__(self) -> None:
        self.rows: dict[int, dict] = {}
        self.about: dict | None = None

    def add(self, trial: int, row: dict, about: dict) -> None:
        self.rows[trial], self.about = row, about


def _parallel_trials(
    spec: str,
    cfg: PlanEvalConfig,
    dataset: Path | list[Path] | None,
    todo: list[int],
    trials: _MemoryLog | TrialLog,
    progress: bool,
) -> None:
    """Each trial of ``todo`` in a pool of ``cfg.workers`` spawned processes (torch and physics one
    thread each), kept in ``trials`` as it finishes."""
    import dataclasses
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    one = dataclasses.replace(cfg, workers=1, threads=1)
    bar = tqdm(total=len(todo), desc=f"eval-plan {cfg.task} {Path(spec).parent.name or spec} x{cfg.workers}",
               disable=not progress)  # fmt: skip
    with ProcessPoolExecutor(cfg.workers, mp_context=mp.get_context("spawn"), initializer=_one_thread) as pool:
        futures = {pool.submit(_run_trials, spec, one, dataset, [k], False, None): k for k in todo}
        try:
            for future in as_completed(futures):
                rows, about = future.result()
                trials.add(futures[future], rows[0], about)
                bar.update(1)
        finally:
            bar.close()


def _one_thread() -> None:
    torch.set_num_threads(1)


def _run_trials(
    spec: str,
    cfg: PlanEvalConfig,
    dataset: Path | list[Path] | None,
    trials: Iterable[int],
    progress: bool,
    trace: list[dict] | None,
    done: Callable[[int, dict, dict], None] | None = None,
) -> tuple[list[dict], dict]:
    """Trials ``cfg.seed + k`` for each ``k`` of ``trials``: their rows, and what the report says about
    the planner (name, tactile use, action scale, dataset); ``done(k, row, about)`` is called as each
    trial finishes."""
    from vtdata.learning.cache import load_caches
    from vtwm.checkpoint import load_model

    model, ckpt = (None, {}) if spec in REFERENCES else load_model(Path(spec))
    if model is None:
        roots = [Path(d) for d in (dataset if isinstance(dataset, list) else [dataset] if dataset else [])]
        if not roots:
            raise VtdataError(f"{spec} needs --dataset DIR: the encoders and recording it plans through")
        from vtdata.dataset.reader import dataset_for_task

        root = dataset_for_task(roots, cfg.task) or roots[0]
        ckpt = {"model_config": {"use_tactile": False}, "encoder_identity": _cache_identity(root)}
    else:
        roots = checkpoint_datasets(Path(spec), ckpt, dataset)
        root = checkpoint_dataset(Path(spec), ckpt, dataset, cfg.task)
    trained_on_task = VtDataset(root).task == cfg.task
    if not trained_on_task:
        logger.info("%s was not trained on %s: observing it through %s's encoders", spec, cfg.task, root)
    encoder = LiveEncoder(root, ckpt)
    chunks = np.concatenate(load_caches(roots, use_tactile=False).actions)  # (N, A, 8): all the training data
    scale = ActionScale.from_chunks(chunks)
    planner = make_planner(spec, cfg, root, scale, model)
    env = SimEnv(cfg.task, VtDataset(root).env_config(render_tactile=encoder.use_tactile))
    goals = None
    if cfg.goal_dataset is not None:
        phases = planning_episode(env, cfg.protocol).subgoals
        goals = dataset_goals(cfg.goal_dataset, cfg.task, phases)
    about = {"planner": planner.name, "use_tactile": encoder.use_tactile, "action_scale": scale.to_dict(),
             "dataset": str(root), "trained_on_task": trained_on_task}  # fmt: skip
    rows = []
    try:
        for k in tqdm(
            list(trials), desc=f"eval-plan {cfg.task} {Path(spec).parent.name or spec}", disable=not progress
        ):
            images = goals[k % len(goals)] if goals is not None else None
            rows.append(_plain_row(run_trial(env, encoder, planner, cfg.seed + k, cfg, images, trace)))
            if done is not None:
                done(k, rows[-1], about)
    finally:
        env.close()
        planner.close()
    return rows, about


def _plain_row(row: dict) -> dict:
    """``row`` as JSON would give it back (plain bools and floats), so a resumed trial reads the same."""
    import json

    return json.loads(json.dumps(row, default=lambda v: v.tolist() if hasattr(v, "tolist") else str(v)))


def _cache_identity(root: Path) -> str:
    import json

    from vtdata.learning.cache import cache_info

    return json.dumps(cache_info(root)["identities"], sort_keys=True)
