"""Planning in the simulator: CEM towards goal images, executed through the IK controller.

Per trial, the task's scripted demonstrator runs from the trial's seed and gives the planning episode
(:mod:`teleop.demos.milestones`). With ``protocol="paper"`` (VT-WM's) the trial starts where the task
says (the reset, or the demonstrator's state as a phase begins: above the button, plate in grasp)
and plans through its subgoals (the demonstrator's frames as named phases end); with ``"final"`` it
starts from the reset with the demonstrator's last frame as the one goal. Each subgoal gets up to
``attempts`` CEM calls of ``H`` steps, each executed open loop (or, with ``mpc``, one step at a time)
from a fresh context; the next subgoal starts once it is reached (wrist within 3 cm and every object
within 2 cm of the demonstrator's state there) or the calls are spent; with ``redemo_distance``, a
subgoal missed with an object astray runs the demonstrator again from there for the rest
(:func:`redemonstrate`). Success is the task's own predicate at the end. The settings:
:mod:`vtdata.eval.plan_config`.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np
import torch

from teleop.demos.milestones import Demonstration, Milestone, demonstrate
from teleop.env import Frame, SimEnv, SimState
from teleop.errors import TeleopError
from teleop.tasks.base import PlanningEpisode
from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtdata.eval.observe import LiveEncoder, cache_identity
from vtdata.eval.plan_config import MAX_REDEMOS, PlanEvalConfig
from vtdata.eval.planners import (
    CopyLastPlanner,
    Goal,
    Observation,
    OraclePlanner,
    Planner,
    RandomPlanner,
    WorldModelPlanner,
    goal_gaps,
    hand_moves,
    object_tolerances,
    reached,
    state_distance,
)
from vtwm.cem import ActionScale

logger = logging.getLogger(__name__)


def planning_episode(
    env: SimEnv, protocol: str, start: str = "task", subgoals: tuple[str, ...] = ()
) -> PlanningEpisode:
    """The task's own planning episode (``paper``; its start and subgoals replaced by ``start`` and
    ``subgoals`` where given), or reset -> last frame (``final``)."""
    if protocol != "paper":
        return PlanningEpisode()
    declared = env.task.planning
    return PlanningEpisode(
        start=declared.start if start == "task" else None if start == "reset" else start,
        subgoals=tuple(subgoals) or declared.subgoals,
    )


def setup_trial(env: SimEnv, cfg: PlanEvalConfig, seed: int, state: SimState | None = None) -> Demonstration:
    """The demonstrator run from ``seed`` under the protocol's planning episode (from ``state`` instead
    of the reset where given: see :func:`~teleop.demos.milestones.demonstrate`)."""
    task = env.task
    declared = task.planning
    task.planning = planning_episode(env, cfg.protocol, cfg.start, cfg.subgoals)  # (shadowed for this run only)
    try:
        every = round(cfg.subgoal_every / env.config.ctrl_dt)
        steps = round(cfg.max_demo_seconds / env.config.ctrl_dt)
        demo = demonstrate(env, seed, steps, every=every, phase_ends=cfg.phase_subgoals, state=state)
    finally:
        task.planning = declared
    if not demo.success:
        logger.warning("the demonstrator did not succeed from seed %d; its frames are the goals anyway", seed)
    return demo


def redemonstrate(env: SimEnv, cfg: PlanEvalConfig, seed: int) -> list[Milestone]:
    """The demonstrator's subgoals from where the trial is now (``--redemo-distance``), the simulator
    left as it was; none where the demonstrator cannot go on from here."""
    here = env.snapshot()
    try:
        return setup_trial(env, cfg, seed, state=here).subgoals
    except TeleopError as error:
        logger.warning(
            "seed %d: no subgoals from the demonstrator from here (%s); going on with the old ones", seed, error
        )
        return []
    finally:
        env.restore(here, observe=False)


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

    def observation(
        self, sim: SimState | None = None, wrist: tuple[np.ndarray, np.ndarray] | None = None
    ) -> Observation:
        vision = torch.stack(self.vision)
        present = [t for t in self.tactile if t is not None]
        tactile = torch.stack(present) if present and len(present) == len(self.tactile) else None
        past = torch.stack(self.chunks) if self.chunks else torch.zeros(0, self.chunk_len, 8)
        return Observation(vision, tactile, past, sim, wrist)


def subgoal_spread(cfg: PlanEvalConfig, k: int, move: int) -> float:
    """The factor on CEM's initial spread and clip for subgoal ``k``, whose hand ``move`` is ``move`` (1
    closes, -1 opens, 0 neither; see :func:`~vtdata.eval.planners.hand_moves`): ``first_spread`` at the
    first subgoal, times ``grasp_spread`` or ``release_spread`` where the hand closes or opens."""
    at_move = {1: cfg.grasp_spread, -1: cfg.release_spread, 0: 1.0}
    return (cfg.first_spread if k == 0 else 1.0) * at_move[move]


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
    subgoals, tolerances, moves = _subgoals([], [], [], demo.subgoals, cfg, float(frame.hand_state))
    k, redemos = -1, 0
    while k + 1 < len(subgoals):
        k += 1
        milestone = subgoals[k]
        image = goal_images[k] if goal_images is not None else milestone.frame.scene
        assert image is not None
        goal = Goal.of_frame(encoder.encode_scene(image), milestone.frame)
        if cfg.cost == "latent+touch":
            goal.touch = encoder.encode_touch(milestone.frame)
        cost, calls, there = float("nan"), 0, False
        for calls in range(1, cfg.attempts + 1):
            context = _Context(planner.context, chunk)
            context.add(latents, None)
            left = horizon
            while left > 0:
                t0 = time.perf_counter()
                sim = env.snapshot() if isinstance(planner, OraclePlanner) else None
                obs = context.observation(sim, (frame.wrist_pos, frame.wrist_quat))
                hand = goal.hand if cfg.cem.hand_init == "goal" else frame.hand_state
                spread = subgoal_spread(cfg, k, moves[k])
                result = planner.plan(obs, goal, left, seed * 1000 + plans, hand=hand, spread=spread)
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
            there = reached(frame, goal, tolerances[k])
            if cfg.final_success and k == len(subgoals) - 1:
                there = there and bool(frame.success)  # the last subgoal: the task done, not only near it
            if there:
                break
        wrist_gap, object_gap = goal_gaps(frame, goal)
        rows.append(
            {
                "phase": milestone.phase,
                "reached": there,
                "calls": calls,
                "final_cost": cost,
                "final_distance_m": state_distance(frame.wrist_pos, frame.env_state, goal),
                "wrist_distance_m": wrist_gap,
                "object_distance_m": object_gap,  # the farthest object's
                "object_tolerance_m": tolerances[k],
            }
        )
        if not there and cfg.redemo_distance is not None and object_gap > cfg.redemo_distance and redemos < MAX_REDEMOS:
            fresh = redemonstrate(env, cfg, seed)
            if fresh:  # the rest of the trial plans through the demonstrator's subgoals from here
                redemos += 1
                rows[-1]["redemo"] = True
                subgoals, tolerances, moves = _subgoals(subgoals[: k + 1], tolerances[: k + 1], moves[: k + 1],
                                                        fresh, cfg, float(frame.hand_state))  # fmt: skip
    return {
        "seed": seed,
        "success": bool(frame.success),
        "demo_success": demo.success,
        "start": demo.start.phase,
        "subgoals": rows,
        "subgoals_reached": sum(r["reached"] for r in rows),
        "redemos": redemos,
        "plans": plans,
        "plan_time_s": plan_time,
        "plan_time_per_plan_s": plan_time / max(plans, 1),
        "final_cost": rows[-1]["final_cost"] if rows else None,
    }


def _subgoals(
    done: list[Milestone],
    tolerances: list[float],
    moves: list[int],
    fresh: list[Milestone],
    cfg: PlanEvalConfig,
    hand: float,
) -> tuple[list[Milestone], list[float], list[int]]:
    """``done`` followed by ``fresh``, with each subgoal's object tolerance and hand move (see
    :func:`~vtdata.eval.planners.hand_moves`; ``hand``: the hand's closure as ``fresh`` begins)."""
    hands = [float(m.frame.hand_state) for m in fresh]
    tolerances = tolerances + object_tolerances(hands, cfg.object_tolerance, cfg.place_tolerance)
    return done + fresh, tolerances, moves + hand_moves(hands, hand)


def oracle_encoder(root: Path, touch: bool = False) -> LiveEncoder:
    """The :class:`LiveEncoder` the reference planners observe through: ``root``'s scene encoder (and,
    with ``touch``, its tactile encoders: the oracle's ``latent+touch`` cost)."""
    return LiveEncoder(root, {"model_config": {"use_tactile": touch}, "encoder_identity": cache_identity(root)})


def make_planner(
    spec: str, cfg: PlanEvalConfig, root: Path, scale: ActionScale, ckpt_model: object = None,
    live: LiveEncoder | None = None,
) -> Planner:  # fmt: skip
    """The planner ``spec`` names: a loaded checkpoint's model, ``oracle``, ``copy-last`` or ``random``
    (the oracle's ``latent+touch`` cost encodes touch with ``live``, a :class:`LiveEncoder` with touch),
    with ``cfg.wrist_weight``'s wrist term."""
    planner = _planner(spec, cfg, root, scale, ckpt_model, live)
    planner.wrist_weight, planner.wrist_angle_unit = cfg.wrist_weight, math.radians(cfg.wrist_angle_unit)
    return planner


def _planner(
    spec: str, cfg: PlanEvalConfig, root: Path, scale: ActionScale, ckpt_model: object, live: LiveEncoder | None
) -> Planner:
    tactile_model = getattr(getattr(ckpt_model, "config", None), "use_tactile", False)
    if cfg.cost == "latent+touch" and not (tactile_model or spec == "oracle"):
        raise VtdataError(
            f"--cost latent+touch scores imagined touch: only a world model with a tactile stream (VT-WM) or the "
            f"oracle can plan with it, not {spec}; use --cost latent"
        )
    if spec == "oracle":
        from vtdata.learning.cache import cache_specs
        from vtdata.learning.encoders import scene_encoder

        ds = VtDataset(root)
        encoder = scene_encoder(ds, cache_specs(root)["vision"])
        touch = None
        if cfg.cost == "latent+touch":
            live = live if live is not None and live.use_tactile else oracle_encoder(root, touch=True)
            touch = live.encode_touch_batch
        return OraclePlanner(
            cfg.task, ds.env_config(), encoder, scale, cfg.cem, cfg.cost, cfg.threads, touch, cfg.touch_weight
        )
    if cfg.cost == "privileged":
        raise VtdataError(f"--cost privileged reads the true state: only the oracle can plan with it, not {spec}")
    if spec == "copy-last":
        return CopyLastPlanner(scale, cfg.cem)
    if spec == "random":
        return RandomPlanner(scale, cfg.cem)
    assert ckpt_model is not None
    return WorldModelPlanner(
        ckpt_model,  # type: ignore[arg-type]
        scale,
        cfg.cem,
        cached=not cfg.exact_rollout,
        cost=cfg.cost,
        touch_weight=cfg.touch_weight,
    )
