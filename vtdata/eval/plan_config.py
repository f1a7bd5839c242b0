"""What ``vtdata eval-plan`` does: its settings, checked as a whole before any trial runs."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from teleop.errors import InvalidName
from teleop.tasks import names as task_names
from vtdata.errors import VtdataError
from vtdata.eval.planners import COSTS, OBJECT_REACHED
from vtwm.cem import CEMConfig, CEMError

GOALS = ("demo", "dataset")
PROTOCOLS = ("paper", "final")
ACTION_SCALES = ("shared", "task")
MAX_REDEMOS = 4  # runs of the demonstrator from a trial gone astray (--redemo-distance), per trial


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
        redemo_distance: Where a subgoal's calls are spent without reaching it and an object is farther
            than this from where the demonstrator had it [m], run the demonstrator again from the trial's
            state (the cube the plan pushed or dropped, where it lies now; held off centre, from the
            hand) and plan the rest of the trial through its subgoals, up to ``MAX_REDEMOS`` times a
            trial. None: the subgoals of the demonstration from the trial's start alone, the paper's way.
        final_success: The last subgoal counts as reached only once the task's own predicate holds too
            (a press the cap's 2 cm tolerance lets through half done gets the rest of its calls). False:
            the wrist and object tolerances alone, as at every other subgoal.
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
    redemo_distance: float | None = None
    final_success: bool = False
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
        if self.redemo_distance is not None and (not self.redemo_distance > 0 or self.goal != "demo"):
            raise VtdataError(
                f"--redemo-distance must be > 0 [m] and takes subgoals from the demonstrator (--goal demo), got "
                f"{self.redemo_distance} with --goal {self.goal}"
            )
        if self.goal == "dataset" and self.goal_dataset is None:
            raise VtdataError("goal='dataset' needs goal_dataset (a dataset with successful episodes of the task)")
