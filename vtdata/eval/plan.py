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
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from teleop.demos.milestones import Demonstration, demonstrate
from teleop.env import Frame, SimEnv, SimState
from teleop.errors import InvalidName
from teleop.tasks import names as task_names
from teleop.tasks.base import PlanningEpisode
from vtdata.dataset import schema
from vtdata.dataset.reader import VtDataset
from vtdata.errors import VtdataError
from vtdata.eval.observe import LiveEncoder, cache_identity
from vtdata.eval.planners import (
    COSTS,
    OBJECT_REACHED,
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
from vtwm.cem import ActionScale, CEMConfig, CEMError

logger = logging.getLogger(__name__)

GOALS = ("demo", "dataset")
PROTOCOLS = ("paper", "final")
ACTION_SCALES = ("shared", "task")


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
        start: With protocol paper: where a trial starts instead of the task's declared start (``task``):
            ``reset``, or a phase of the demonstrator (the state at its first frame).
        subgoals: With protocol paper: the phases whose ends are the subgoals instead of the task's
            declared ones (empty: the task's; ``done``: the demonstrator's last frame).
        cost: latent (L2 of the vision latents, what a world model can score), privileged (the wrist's and
            objects' distance to the goal state: the oracle only) or latent+touch (latent plus the L2 of the
            imagined tactile latents to the goal frame's: a world model that imagines touch, VT-WM, or the oracle).
        touch_weight: Weight of the touch term of ``latent+touch`` (1: an equal per-element error weighs
            the same in both streams).
        wrist_weight: Add this times the wrist term to every planner's cost: how far the plan's commanded
            wrist pose ends from the subgoal frame's, in reach units (1: 3 cm or 30 degrees; see
            :mod:`vtwm.wrist_cost`). The robot's own proprioception, no model needed (``random`` searches
            nothing, so draws its plans as without it). 0: none, the paper's.
        wrist_angle_unit: The wrist term's angle that weighs as much as 3 cm [deg]; 30 by default. On
            stack_cubes the wrist stayed 16-21 degrees turned from the demonstrator's through the approach
            (0.6 units, against the cube's image) and the fingers came down on the cube's edge; 10 turned it
            there, and with ``grasp_spread`` 0.5 lost other trials later (docs/study-log.md, twelfth session).
        max_demo_seconds: Longest demonstration run for the goals [s].
        subgoal_every: Also take an intermediate subgoal from the demonstrator whenever this long has passed
            since the start or the previous subgoal [s] (0: the protocol's subgoals only, the paper's way).
        phase_subgoals: Also take a subgoal from the demonstrator as each of its phases ends (up to the
            protocol's last subgoal), so that no subgoal spans a phase change: with ``--hand-init goal``
            the plan's hand is the subgoal's, and a subgoal that takes the end of stack_cubes' descent and
            the closing of the hand together pinches the cube's top before the wrist is down. False: the
            protocol's subgoals only, the paper's way.
        exact_rollout: Rerun the model over the whole window at every imagined step instead of the
            cached rollout (same results within the context, a sliding window beyond; ~5x slower).
        action_scale: Where CEM's action scale (its spread per action dimension, see
            :class:`~vtwm.cem.ActionScale`) comes from: ``shared``, every dataset the planner was trained on
            (or, for the reference planners, every ``--dataset``), the way the models were trained; or
            ``task``, the planned task's dataset alone (one of them must be the task's).
        first_spread: Factor on CEM's initial spread and clip (``cem.init_std``, ``cem.bound``) for a
            trial's first subgoal alone (1: every subgoal alike, the paper's way). push's first subgoal is
            the long approach from the reset, which the paper's spread does not reach; stack_cubes' later
            subgoals (grasp, place) fail with twice that spread.
        grasp_spread: The same factor at a subgoal on the way to which the hand closes (a grasp, see
            :func:`~vtdata.eval.planners.hand_moves`; 1: like the others, the paper's way). With the
            paper's spread a grasp plan's wrist wanders a few cm while the fingers close, and pushes or
            tips the cube it is closing on (stack_cubes, docs/study-log.md) though it ends on target.
        release_spread: The same at a subgoal on the way to which the closed hand opens (a release);
            rack_plate's plate, set down in its slot, is pushed out of it (1 cm of play) by the wrist's
            wandering while the fingers open.
        object_tolerance: A subgoal is reached (no further CEM call for it) with the wrist within 3 cm
            of the subgoal frame's and every task object within this distance of where it was then [m];
            2 cm by default. stack_cubes' placement counted as reached with the cube 2.8 cm off the lower
            one's centre, and the cube tipped off its edge as the hand opened; 0.01 asks for more calls
            (and spends them on the grasp and the carry too, where the fingers move the cube).
        place_tolerance: The same at a subgoal after which the demonstrator's hand opens (a placement:
            what is held is let go where it is then) [m]; None: ``object_tolerance`` there too.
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
    start: str = "task"
    subgoals: tuple[str, ...] = ()
    cost: str = field(default="latent", metadata={"choices": COSTS})
    touch_weight: float = 1.0
    wrist_weight: float = 0.0
    wrist_angle_unit: float = 30.0
    max_demo_seconds: float = 40.0
    subgoal_every: float = 0.0
    phase_subgoals: bool = False
    exact_rollout: bool = False
    action_scale: str = field(default="shared", metadata={"choices": ACTION_SCALES})
    first_spread: float = 1.0
    grasp_spread: float = 1.0
    release_spread: float = 1.0
    object_tolerance: float = OBJECT_REACHED
    place_tolerance: float | None = None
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
        if self.phase_subgoals and (self.goal != "demo" or self.protocol != "paper"):
            raise VtdataError(
                "--phase-subgoals takes the demonstrator's phase ends as subgoals: it needs --goal demo and "
                f"--protocol paper, got --goal {self.goal} --protocol {self.protocol}"
            )
        if self.workers < 1 or self.threads < 1:
            raise VtdataError(f"workers and threads must be >= 1, got {self.workers} and {self.threads}")
        if self.trials < 1 or self.attempts < 1:
            raise VtdataError(f"trials and attempts must be >= 1, got {self.trials} and {self.attempts}")
        if not self.touch_weight > 0:
            raise VtdataError(f"--touch-weight must be > 0, got {self.touch_weight}")
        if not self.wrist_weight >= 0:
            raise VtdataError(f"--wrist-weight must be >= 0 (0: no wrist term), got {self.wrist_weight}")
        if not 0 < self.wrist_angle_unit <= 180:
            raise VtdataError(
                f"--wrist-angle-unit must be in (0, 180] [deg] (the default: 30), got {self.wrist_angle_unit}"
            )
        if not self.object_tolerance > 0:
            raise VtdataError(
                f"--object-tolerance must be > 0 [m] (the default: {OBJECT_REACHED:g}), got {self.object_tolerance}"
            )
        if self.place_tolerance is not None and not self.place_tolerance > 0:
            raise VtdataError(
                f"--place-tolerance must be > 0 [m] (or left out: --object-tolerance), got {self.place_tolerance}"
            )
        for flag, factor, which in (("--first-spread", self.first_spread, "the first subgoal"),
                                    ("--grasp-spread", self.grasp_spread, "a grasp's subgoal"),
                                    ("--release-spread", self.release_spread, "a release's subgoal")):  # fmt: skip
            if not factor > 0:
                raise VtdataError(f"{flag} must be > 0 (1: {which} like the others), got {factor}")
            try:  # CEM's own checks of the widened spread and clip, before any trial runs
                self.cem.widened(factor)
            except CEMError as error:
                raise VtdataError(f"{flag} {factor:g} gives {which}: {error}") from None
        if self.seed < 0 or not self.max_demo_seconds > 0:
            raise VtdataError(f"need seed >= 0 and max_demo_seconds > 0, got {self.seed} and {self.max_demo_seconds}")
        for name, value, valid in (("goal", self.goal, GOALS), ("protocol", self.protocol, PROTOCOLS), ("cost", self.cost, COSTS),
                                   ("action_scale", self.action_scale, ACTION_SCALES)):  # fmt: skip
            if value not in valid:
                raise VtdataError(f"Unknown {name} {value!r}. Available: {', '.join(valid)}")
        self.subgoals = tuple(self.subgoals)
        if self.protocol != "paper" and (self.start != "task" or self.subgoals):
            raise VtdataError(
                "--start and --subgoals change the paper protocol's planning episode: use --protocol paper"
            )
        if self.goal == "dataset" and self.goal_dataset is None:
            raise VtdataError("goal='dataset' needs goal_dataset (a dataset with successful episodes of the task)")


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


def setup_trial(env: SimEnv, cfg: PlanEvalConfig, seed: int) -> Demonstration:
    """The demonstrator run from ``seed`` under the protocol's planning episode."""
    task = env.task
    declared = task.planning
    task.planning = planning_episode(env, cfg.protocol, cfg.start, cfg.subgoals)  # (shadowed for this run only)
    try:
        every = round(cfg.subgoal_every / env.config.ctrl_dt)
        steps = round(cfg.max_demo_seconds / env.config.ctrl_dt)
        demo = demonstrate(env, seed, steps, every=every, phase_ends=cfg.phase_subgoals)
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

    def observation(
        self, sim: SimState | None = None, wrist: tuple[np.ndarray, np.ndarray] | None = None
    ) -> Observation:
        vision = torch.stack(self.vision)
        present = [t for t in self.tactile if t is not None]
        tactile = torch.stack(present) if present and len(present) == len(self.tactile) else None
        past = torch.stack(self.chunks) if self.chunks else torch.zeros(0, self.chunk_len, 8)
        return Observation(vision, tactile, past, sim, wrist)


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
    hands = [float(m.frame.hand_state) for m in demo.subgoals]
    tolerances = object_tolerances(hands, cfg.object_tolerance, cfg.place_tolerance)
    moves = hand_moves(hands, float(frame.hand_state))
    at_move = {1: cfg.grasp_spread, -1: cfg.release_spread, 0: 1.0}  # CEM's spread where the hand closes, opens
    for k, milestone in enumerate(demo.subgoals):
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
                spread = (cfg.first_spread if k == 0 else 1.0) * at_move[moves[k]]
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
