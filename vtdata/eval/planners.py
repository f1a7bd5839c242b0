"""What plans towards a goal in ``vtdata eval-plan``: a world model, and the references it is calibrated
against.

- :class:`WorldModelPlanner`: CEM in a trained world model's imagination (VT-WM, V-WM).
- :class:`OraclePlanner`: the same CEM with the true simulator as its model: every candidate is run
  from the current state (restored per candidate) and scored with the same latent cost through the
  same encoder (with ``cost="latent+touch"``, the candidates' fingertip images too, through the same
  tactile encoders), or with the privileged state distance (``cost="privileged"``). An upper bound: if
  it fails, the protocol or the cost is wrong, not the model.
- :class:`CopyLastPlanner`: a "model" that imagines the last frame forever (every candidate costs the
  same), and :class:`RandomPlanner`: plans drawn at random. Floors.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from teleop.camera import SceneCamera
from teleop.env import EnvConfig, Frame, SimEnv, SimState
from teleop.names import PALM_SITE
from teleop.rollout import BatchRollout
from teleop.scene import SCENE_CAMERA
from vtwm.cem import (
    PLAN_DIM,
    ActionScale,
    CEMConfig,
    CEMResult,
    cem,
    latent_goal_cost,
    latent_touch_goal_cost,
)
from vtwm.encoders.base import FrameEncoder
from vtwm.model import WorldModel
from vtwm.wrist_cost import ROTATION_UNIT, with_wrist_term

Cost = Callable[[torch.Tensor], torch.Tensor]
REFERENCES = ("oracle", "copy-last", "random")  # --checkpoint names that are not checkpoint files
COSTS = ("latent", "privileged", "latent+touch")
WRIST_REACHED = 0.03  # a subgoal is reached with the wrist this close to the demonstrator's [m]
OBJECT_REACHED = 0.02  # and every object this close to where it was then [m]
HAND_CLOSED = 0.8  # a subgoal's hand closure from which it holds what it grasped
HAND_OPENS = 0.2  # the hand's closure falls this much from one subgoal to the next: it lets go in between


@dataclass
class Goal:
    """A (sub)goal: the goal image's vision latent, and the privileged state it shows.

    Attributes:
        latent: Vision latent ``(Sv, Dv)`` of the goal image.
        wrist_pos: Wrist position then [m] ``(3,)``.
        objects: Object positions then [m] ``(O, 3)``.
        hand: Hand closure then (0 open .. 1 closed); the planner's hand under ``--hand-init goal``.
        touch: Tactile latents ``(St, Dt)`` of the goal frame (for ``--cost latent+touch``), or None.
        wrist_quat: Wrist orientation then (w, x, y, z) ``(4,)`` (for ``--wrist-weight``), or None.
    """

    latent: torch.Tensor
    wrist_pos: np.ndarray
    objects: np.ndarray
    hand: float = 0.0
    touch: torch.Tensor | None = None
    wrist_quat: np.ndarray | None = None

    @classmethod
    def of_frame(cls, latent: torch.Tensor, frame: Frame) -> Goal:
        wrist, objects = frame.wrist_pos.astype(np.float64).copy(), object_positions(frame.env_state)
        quat = frame.wrist_quat.astype(np.float64).copy()
        return cls(latent, wrist, objects, float(frame.hand_state), wrist_quat=quat)


def object_positions(env_state: np.ndarray) -> np.ndarray:
    """``(O, 3)`` object positions out of ``observation.environment_state`` (7 numbers per object)."""
    return np.asarray(env_state, np.float64).reshape(-1, 7)[:, :3]


def state_distance(wrist_pos: np.ndarray, env_state: np.ndarray, goal: Goal) -> float:
    """The privileged cost: wrist distance plus every object's distance to the goal state [m]."""
    objects = object_positions(env_state)
    return float(np.linalg.norm(wrist_pos - goal.wrist_pos) + np.linalg.norm(objects - goal.objects, axis=1).sum())


def goal_gaps(frame: Frame, goal: Goal) -> tuple[float, float]:
    """How far ``frame`` is from ``goal``: the wrist's distance and the farthest object's [m] (0 without objects)."""
    objects = np.linalg.norm(object_positions(frame.env_state) - goal.objects, axis=1)
    return float(np.linalg.norm(frame.wrist_pos - goal.wrist_pos)), float(objects.max(initial=0.0))


def hand_moves(hands: list[float], start_hand: float) -> list[int]:
    """Per subgoal, what the hand does on the way to it: 1, it closes (a grasp: its closure ``hands`` is
    at least ``HAND_CLOSED`` and the hand before it, the previous subgoal's or ``start_hand`` for the
    first, at least ``HAND_OPENS`` more open); -1, it opens (a release: the hand before it closed at
    least ``HAND_CLOSED``, and this one at least ``HAND_OPENS`` more open); 0, neither."""
    before = [start_hand, *hands][: len(hands)]
    return [
        1 if h >= HAND_CLOSED and b <= h - HAND_OPENS else -1 if b >= HAND_CLOSED and h <= b - HAND_OPENS else 0
        for b, h in zip(before, hands, strict=True)
    ]


def object_tolerances(hands: list[float], default: float, place: float | None = None) -> list[float]:
    """Per subgoal, how close every object must be for it to count as reached [m]: ``place`` at a
    subgoal after which the closed hand opens (the next one is a release, see :func:`hand_moves`): what
    it holds is about to be let go where it is. ``default`` everywhere else (and everywhere without
    ``place``)."""
    after = [*hand_moves(hands, hands[0] if hands else 0.0)[1:], 0][: len(hands)]  # what the hand does next
    return [place if place is not None and move == -1 else default for move in after]


def reached(frame: Frame, goal: Goal, object_tolerance: float = OBJECT_REACHED) -> bool:
    """Whether ``frame`` is at ``goal``: the wrist within 3 cm, every object within ``object_tolerance``.

    Args:
        object_tolerance: Farthest an object may be from where it is in the goal state [m].
    """
    wrist, farthest = goal_gaps(frame, goal)
    return wrist <= WRIST_REACHED and farthest <= object_tolerance


@dataclass
class Observation:
    """What a planner sees when it plans.

    Attributes:
        vision: Context vision latents ``(C, Sv, Dv)``.
        tactile: Context tactile latents ``(C, St, Dt)``, or None.
        past: The ``C - 1`` action chunks executed between the context frames ``(C-1, A, 8)``.
        sim: The simulator's state now (only the oracle reads it).
        wrist: The wrist's position [m] and orientation (w, x, y, z) now, the robot's own proprioception
            (read by the wrist term of ``--wrist-weight``), or None.
    """

    vision: torch.Tensor
    tactile: torch.Tensor | None
    past: torch.Tensor
    sim: SimState | None = None
    wrist: tuple[np.ndarray, np.ndarray] | None = None


class Planner:
    """Plans ``horizon`` 6 Hz steps towards a goal; subclasses say through what.

    Args:
        scale: Plan units -> dataset action chunks.
        config: CEM settings (its horizon is the longest plan).
        context: Context frames the planner keeps (1 for planners without a model).
        use_tactile: The planner reads tactile latents.

    Attributes:
        wrist_weight: Weight of the wrist term added to the cost (:func:`vtwm.wrist_cost.with_wrist_term`:
            the plan's commanded wrist pose against the goal frame's); 0, the paper's way: none.
        wrist_angle_unit: The wrist term's angle that weighs as much as 3 cm [rad].
    """

    name = "planner"

    def __init__(self, scale: ActionScale, config: CEMConfig, context: int = 1, use_tactile: bool = False) -> None:
        self.scale, self.config, self.context, self.use_tactile = scale, config, context, use_tactile
        self.wrist_weight, self.wrist_angle_unit = 0.0, ROTATION_UNIT

    def plan(
        self, obs: Observation, goal: Goal, horizon: int, seed: int, hand: float | None = None, spread: float = 1.0
    ) -> CEMResult:
        """Best plan ``(horizon, 7)`` in plan units; ``hand``: the hand's closure now (0..1), CEM's
        initial hand mean with ``hand_init="hold"``; ``spread``: a factor on the config's initial spread
        and clip for this call."""
        cfg = dataclasses.replace(self.config.widened(spread), horizon=horizon, seed=seed)
        return cem(self.cost(obs, goal), PLAN_DIM, cfg, cfg.initial_mean(PLAN_DIM, hand))

    def cost(self, obs: Observation, goal: Goal) -> Cost:
        """What CEM minimizes: :meth:`batched_cost`, plus the wrist term when ``wrist_weight`` > 0."""
        base = self.batched_cost(obs, goal)
        if not self.wrist_weight:
            return base
        if obs.wrist is None or goal.wrist_quat is None:
            raise ValueError(
                "the wrist term needs the wrist pose now (Observation.wrist) and the goal's (Goal.wrist_quat)"
            )
        goal_pose = (goal.wrist_pos, goal.wrist_quat)
        return with_wrist_term(base, self.scale, self.wrist_weight, obs.wrist, goal_pose, self.wrist_angle_unit)

    def batched_cost(self, obs: Observation, goal: Goal) -> Cost:
        """The cost CEM minimizes: ``(P, H, 7)`` candidates -> ``(P,)``."""
        raise NotImplementedError

    def imagine(self, obs: Observation, plan: torch.Tensor) -> torch.Tensor | None:
        """Imagined vision latents ``(H, Sv, Dv)`` of one plan (None for planners that imagine nothing)."""
        return None

    def close(self) -> None:
        return None


class WorldModelPlanner(Planner):
    """CEM in a trained world model's imagination, scored by the latent goal cost.

    Args:
        cost: ``latent`` (the vision latents, the paper's) or ``latent+touch`` (plus the imagined tactile
            latents against the goal frame's: a model that imagines touch only).
        touch_weight: Weight of the touch term under ``latent+touch``.
    """

    name = "world model"

    def __init__(
        self,
        model: WorldModel,
        scale: ActionScale,
        config: CEMConfig,
        cached: bool = True,
        cost: str = "latent",
        touch_weight: float = 1.0,
    ) -> None:
        super().__init__(scale, config, model.config.context, model.config.use_tactile)
        if cost not in ("latent", "latent+touch"):
            raise ValueError(f"a world model plans with --cost latent or latent+touch, not {cost!r}")
        if cost == "latent+touch" and not model.config.use_tactile:
            raise ValueError("--cost latent+touch needs a model that imagines touch; this one is vision-only (V-WM)")
        self.model, self.cached, self.cost_kind, self.touch_weight = model, cached, cost, touch_weight

    def _rollout(self, obs: Observation) -> Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor | None]]:
        def rollout(chunks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:  # (P, H, A, 8) -> latents
            actions = torch.cat([obs.past[None].expand(chunks.shape[0], -1, -1, -1), chunks], dim=1)
            return self.model.rollout(obs.vision, actions, obs.tactile, cached=self.cached)  # (P, H, S, D) each

        return rollout

    def batched_cost(self, obs: Observation, goal: Goal) -> Cost:
        rollout = self._rollout(obs)
        if self.cost_kind == "latent":
            return latent_goal_cost(lambda chunks: rollout(chunks)[0], goal.latent, self.scale)
        if goal.touch is None:
            raise ValueError("--cost latent+touch needs the goal's tactile latents (Goal.touch)")
        return latent_touch_goal_cost(rollout, goal.latent, goal.touch, self.scale, self.touch_weight)

    def imagine(self, obs: Observation, plan: torch.Tensor) -> torch.Tensor:
        return self._rollout(obs)(self.scale.to_chunks(plan)[None])[0][0]


class CopyLastPlanner(Planner):
    """A model that imagines the last context frame forever: every candidate costs the same."""

    name = "copy-last"

    def batched_cost(self, obs: Observation, goal: Goal) -> Cost:
        def rollout(chunks: torch.Tensor) -> torch.Tensor:
            return obs.vision[-1].expand(chunks.shape[0], chunks.shape[1], -1, -1)

        return latent_goal_cost(rollout, goal.latent, self.scale)

    def imagine(self, obs: Observation, plan: torch.Tensor) -> torch.Tensor:
        return obs.vision[-1].expand(plan.shape[0], -1, -1)


class RandomPlanner(Planner):
    """Plans drawn from CEM's initial distribution (no search)."""

    name = "random"

    def plan(
        self, obs: Observation, goal: Goal, horizon: int, seed: int, hand: float | None = None, spread: float = 1.0
    ) -> CEMResult:
        g = torch.Generator().manual_seed(seed)
        cfg = self.config.widened(spread)
        plan = (cfg.init_std * torch.randn((horizon, PLAN_DIM), generator=g)).clamp(-cfg.bound, cfg.bound)
        return CEMResult(plan, math.nan)


class OraclePlanner(Planner):
    """CEM with the true simulator as the model.

    Every iteration runs all candidates from the current state (``obs.sim``) at once through the same
    IK controller and physics (:class:`teleop.rollout.BatchRollout`: what stepping the environment
    would give, without sensing or rendering on the way); only what the cost reads is then computed:
    the last frame of each candidate, rendered and encoded with ``encoder`` (the encoder the world
    models are judged with) for the latent cost, or the wrist and object positions for the
    privileged cost. Under ``latent+touch`` the four fingertip sensors are rendered too and encoded
    with ``touch``, and scored against the goal frame's as a VT-WM's imagined touch is
    (:func:`~vtwm.cem.latent_touch_goal_cost`): the upper bound of planning with touch.

    Args:
        task: Task registry name.
        env_config: The recording's simulation settings (camera included).
        encoder: The scene encoder of the latent cost.
        cost: ``latent``, ``privileged`` or ``latent+touch``.
        threads: Physics threads.
        touch: Fingertip images of ``P`` frames -> their tactile latents ``(P, St, Dt)`` (needed for
            ``latent+touch``; see :meth:`vtdata.eval.observe.LiveEncoder.encode_touch_batch`).
        touch_weight: Weight of the touch term under ``latent+touch``.
    """

    name = "oracle"

    def __init__(
        self,
        task: str,
        env_config: EnvConfig,
        encoder: FrameEncoder,
        scale: ActionScale,
        config: CEMConfig,
        cost: str = "latent",
        threads: int = 1,
        touch: Callable[[list[dict[str, np.ndarray]]], torch.Tensor] | None = None,
        touch_weight: float = 1.0,
    ) -> None:
        super().__init__(scale, config)
        if cost not in COSTS:
            raise ValueError(f"the oracle plans with --cost {', '.join(COSTS)}, not {cost!r}")
        if cost == "latent+touch" and touch is None:
            raise ValueError("the oracle's --cost latent+touch needs the tactile encoders (touch=...)")
        self.cost_kind, self.touch, self.touch_weight = cost, touch, touch_weight
        self.encoder = encoder
        self.env = SimEnv(task, dataclasses.replace(env_config, render_camera=False, render_tactile=False))
        self.camera = SceneCamera(self.env.model, SCENE_CAMERA, env_config.camera_height, env_config.camera_width)
        self.batch = BatchRollout(self.env, config.population, threads)
        self.candidates = 0  # simulated so far (for timing)
        self.finals: torch.Tensor | None = None  # the last latent-cost batch's last-frame latents (P, Sv, Dv)

    def batched_cost(self, obs: Observation, goal: Goal) -> Cost:
        if obs.sim is None:
            raise ValueError("the oracle plans from the simulator's state; the observation has none")
        state, env = obs.sim, self.env
        felt = self.cost_kind == "latent+touch"

        def run(chunks: torch.Tensor) -> int:  # (P, H, A, 8): every candidate from ``state``; returns P
            self.batch.run(state, chunks.reshape(chunks.shape[0], -1, 8).numpy().astype(np.float64))
            self.candidates += chunks.shape[0]
            return chunks.shape[0]

        if self.cost_kind == "privileged":

            def privileged(plan: torch.Tensor) -> torch.Tensor:  # (P, H, 7) -> (P,)
                values = []
                for p in range(run(self.scale.to_chunks(plan))):
                    self.batch.load(p)
                    wrist = env.data.site_xpos[env.model.site(PALM_SITE).id]
                    values.append(state_distance(wrist, env.task.environment_state(env.data), goal))
                return torch.tensor(values)

            return privileged

        def rollout(chunks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
            """The candidates' last frames, as a world model's rollout: vision ``(P, 1, Sv, Dv)`` and,
            under latent+touch, tactile ``(P, 1, St, Dt)`` latents."""
            finals, tips = [], []
            for p in range(run(chunks)):
                self.batch.load(p)
                finals.append(self.camera.render(env.data, env.task.decorate_scene))
                if felt:
                    tips.append({s.tip.finger: s.render(env.model, env.data)[0] for s in env.sensors})
            with torch.no_grad():
                vision = self.encoder.encode(torch.from_numpy(np.stack(finals)))[:, None]
            self.finals = vision[:, 0]
            return vision, (self.touch(tips)[:, None] if felt and self.touch is not None else None)

        if not felt:
            return latent_goal_cost(lambda chunks: rollout(chunks)[0], goal.latent, self.scale)
        if goal.touch is None:
            raise ValueError("--cost latent+touch needs the goal's tactile latents (Goal.touch)")
        return latent_touch_goal_cost(rollout, goal.latent, goal.touch, self.scale, self.touch_weight)

    def close(self) -> None:
        self.camera.close()
        self.env.close()
