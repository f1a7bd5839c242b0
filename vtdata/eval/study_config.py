"""What ``vtdata study`` runs: :class:`StudyConfig`, its choices, and the planning options a plan
folder's name records (:func:`option_parts`)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from vtdata.errors import VtdataError

if TYPE_CHECKING:
    from vtdata.eval.plan_config import PlanEvalConfig

HAND_INITS = ("zero", "hold", "goal")  # the CLI's choices, as vtwm.cem.HAND_INITS (not imported here: torch)
ACTION_SCALES = ("shared", "task")  # the CLI's choices, as vtdata.eval.plan_config.ACTION_SCALES
STAGES = ("record", "encoders", "encode", "ranking", "train", "rollouts", "plan_ranking", "plan", "held_out", "report")
PLANNERS = ("oracle", "vt", "v", "copy-last")
OPTION_STAGES = ("plan_ranking", "plan", "held_out", "report")  # what they do depends on the planning options


@dataclass
class StudyConfig:
    """What ``vtdata study`` runs.

    Attributes:
        out: Study folder (datasets, runs, reports); every stage skips what it finds there.
        tasks: Training tasks.
        episodes: Recorded demonstrations per training task (with failures).
        failure_rate: Share of those run in a failure mode.
        held_out: The held-out task (its demonstrations are added only for the last stage).
        held_out_episodes: Demonstrations of the held-out task added before training continues.
        encoder_steps: Optimizer steps of each offline autoencoder.
        scene_hw: (height, width) the scene encoder sees [px] (train-encoder --scene-hw): 96 x 160 is
            what let the oracle plan push through the latent cost (4/6 against 0/6 at 64 x 96, README),
            for 2x the encoder's training time and 2.5x the world models' vision tokens.
        objective: The scene autoencoder's objective: pixels, objects or metric (see train-encoder).
        encoder_candidates: Candidate-state frames per start state the scene encoder also trains on
            (train-encoder --candidates; 0: recorded frames only).
        encoder_planner_states: After training, refine the scene encoder on the states a latent-cost
            CEM is fooled by, this many per start state (train-encoder --planner-states, its other
            settings at their defaults; 0: no refinement, the paper's way).
        ranking_seeds: Trial seeds (from 10000) over which the ranking stage also ranks the oracle's
            first CEM candidates by their latent cost (``candidate_ranking``; 0: not measured).
        plan_ranking_trials: Trial seeds (from 10000, the plan stage's first) over which the
            plan_ranking stage ranks CEM's first candidates in each world model's imagination against
            the simulator under the planning options (``vtdata eval-ranking``; 0: not measured).
        wm_steps: Optimizer steps of each world model (another number than the default names its own runs and
            results: ``runs/vt-wm-N``, ``wm-N``).
        wm_horizon: Steps each world model rolls out on its own predictions for its sampling loss (train-wm
            --horizon; the paper's 3..5). Up to the context less one (8): from one true frame, as a planner's
            imagination starts. Another number than the default names its own runs and results
            (``runs/vt-sampling-H``, ``sampling-H``).
        wm_token_norm: Streams each world model standardizes per token (train-wm --token-norm: vision,
            tactile; the vision-only model takes the vision alone); any names its own runs and results
            (``runs/vt-token-tactile``, ``token-tactile``).
        continue_steps: Further steps when training continues with the held-out task's demonstrations
            (another number than the default names its own held-out runs and results: ``continue-N``).
        batch_size: World-model windows per step.
        val_fraction: Share of episodes held out for validation.
        trials: Planning trials per task (seeded apart from the recordings).
        planners: oracle, vt, v, copy-last (and random) to run.
        population: CEM candidates per iteration.
        iterations: CEM iterations.
        horizon: CEM horizon in 6 Hz steps.
        hand_init: CEM's initial hand mean (eval-plan --hand-init): zero, the paper's, or hold (the hand's
            closure now, so a grasp is kept from one call to the next).
        hand_constant: One hand command per plan, not per step (eval-plan --hand-constant).
        subgoal_every: Also an intermediate subgoal from the demonstrator whenever this long has passed
            (eval-plan --subgoal-every) [s]; 0: the protocol's subgoals only, the paper's way.
        phase_subgoals: Also a subgoal as each of the demonstrator's phases ends (eval-plan
            --phase-subgoals); False: the protocol's subgoals only, the paper's way.
        action_scale: CEM's action scale (eval-plan --action-scale): shared, from every training task's
            data, the way the models are trained; or task, from the planned task's data alone.
        touch_cost: The planners that feel (the oracle and VT-WM) plan with eval-plan's --cost
            latent+touch: the goal frame's fingertip contacts count in the cost. V-WM and the floors keep
            the latent cost, the only one they can score.
        mpc: Replan after every executed 6 Hz step (eval-plan --mpc, a receding horizon) instead of
            executing each CEM call's plan open loop, the paper's way.
        init_std: CEM's initial spread in plan units (eval-plan --init-std); 1, the paper's.
        bound: CEM's clip of every action entry in plan units (eval-plan --bound); 2, the paper's.
        first_spread: Factor on that spread and clip for each trial's first subgoal alone (eval-plan
            --first-spread); 1, the paper's: every subgoal alike.
        grasp_spread: The same factor at each subgoal on the way to which the hand closes (eval-plan
            --grasp-spread); 1, the paper's.
        release_spread: The same where the closed hand opens (eval-plan --release-spread); 1, the paper's.
        object_tolerance: A subgoal is reached with every task object this close to the subgoal frame's
            (eval-plan --object-tolerance) [m]; 0.02, the default.
        place_tolerance: The same at a subgoal after which the hand lets go (eval-plan --place-tolerance)
            [m]; None: ``object_tolerance`` there too.
        redemo_distance: Where a subgoal is missed with an object farther than this from the
            demonstrator's, the rest of the trial plans through the demonstrator's subgoals from there
            (eval-plan --redemo-distance) [m]; None, the paper's: the first demonstration's alone.
        final_success: The last subgoal is reached only once the task succeeds (eval-plan --final-success).
        noise_beta: CEM's sampling noise, 1/f^beta over the horizon (eval-plan --noise-beta); 0, white, the
            paper's.
        wrist_weight: Every planner's cost also counts the plan's commanded wrist pose against the subgoal
            frame's, this much (eval-plan --wrist-weight); 0, the paper's: images only.
        wrist_angle_unit: The wrist angle that term weighs as much as 3 cm (eval-plan --wrist-angle-unit)
            [deg]; 30, the default.
        threads: Physics threads of the oracle.
        workers: Processes recording episodes and running planning trials at once (record/eval-plan --workers).
        seed: Base seed of the recordings (trials start at 10000).
    """

    out: Path = Path("study")
    tasks: list[str] = field(default_factory=lambda: ["press_button", "push", "wipe_cloth", "stack_cubes"])
    episodes: int = 32
    failure_rate: float = 0.25
    held_out: str = "rack_plate"
    held_out_episodes: int = 20
    encoder_steps: int = 1500
    scene_hw: tuple[int, int] = (96, 160)
    objective: str = "metric"
    encoder_candidates: int = 6
    encoder_planner_states: int = 0
    ranking_seeds: int = 4
    plan_ranking_trials: int = 10
    wm_steps: int = 2000
    wm_horizon: int = 3
    wm_token_norm: list[str] = field(default_factory=list, metadata={"choices": ("vision", "tactile")})
    continue_steps: int = 500
    batch_size: int = 16
    val_fraction: float = 0.15
    trials: int = 20
    planners: list[str] = field(default_factory=lambda: list(PLANNERS))
    population: int = 36
    iterations: int = 10
    horizon: int = 12
    hand_init: str = field(default="zero", metadata={"choices": HAND_INITS})
    hand_constant: bool = False
    subgoal_every: float = 0.0
    phase_subgoals: bool = False
    action_scale: str = field(default="shared", metadata={"choices": ACTION_SCALES})
    touch_cost: bool = False
    mpc: bool = False
    init_std: float = 1.0
    bound: float = 2.0
    first_spread: float = 1.0
    grasp_spread: float = 1.0
    release_spread: float = 1.0
    object_tolerance: float = 0.02
    place_tolerance: float | None = None
    redemo_distance: float | None = None
    final_success: bool = False
    noise_beta: float = 0.0
    wrist_weight: float = 0.0
    wrist_angle_unit: float = 30.0
    threads: int = 2
    workers: int = 1
    seed: int = 0

    def __post_init__(self) -> None:
        from teleop.tasks import names

        unknown = [t for t in [*self.tasks, self.held_out] if t not in names()]
        if unknown:
            raise VtdataError(f"Unknown task(s) {unknown}. Available tasks: {', '.join(names())}")
        bad = [p for p in self.planners if p not in (*PLANNERS, "random")]
        if bad:
            raise VtdataError(f"Unknown planner(s) {bad}. Valid: {', '.join((*PLANNERS, 'random'))}")
        from vtdata.learning.encoders import OBJECTIVES, check_frame_sizes

        if self.objective not in OBJECTIVES:
            raise VtdataError(f"Unknown objective {self.objective!r}. Valid: {', '.join(OBJECTIVES)}")
        if min(self.encoder_candidates, self.ranking_seeds, self.encoder_planner_states, self.plan_ranking_trials) < 0:
            raise VtdataError(
                f"encoder_candidates, encoder_planner_states, ranking_seeds and plan_ranking_trials must be >= 0, "
                f"got {self.encoder_candidates}, {self.encoder_planner_states}, {self.ranking_seeds} and "
                f"{self.plan_ranking_trials}"
            )
        if self.encoder_planner_states and self.objective != "metric":
            raise VtdataError(
                f"--encoder-planner-states needs --objective metric (it trains latent distances on the states' "
                f"positions), not {self.objective}"
            )
        if min(self.episodes, self.held_out_episodes, self.trials, self.wm_steps, self.encoder_steps, self.workers) < 1:
            raise VtdataError("episodes, held_out_episodes, trials, wm_steps, encoder_steps and workers must be >= 1")
        from vtwm.model import ConfigError, WMConfig, check_token_norm

        context = WMConfig().context
        if not 0 <= self.wm_horizon < context:
            raise VtdataError(
                f"wm_horizon must be in 0..{context - 1} (the sampling loss rolls out from at least one of the "
                f"model's {context} context frames), got {self.wm_horizon}"
            )
        try:
            norm = check_token_norm(self.wm_token_norm, label="--wm-token-norm")
        except ConfigError as error:
            raise VtdataError(str(error)) from None
        self.wm_token_norm = [n for n in ("vision", "tactile") if n in norm]  # one order, one run name
        check_frame_sizes(self.scene_hw)
        self.plan_eval_config(self.held_out)  # the planning options, checked as eval-plan checks them
        self.out = Path(self.out)

    def plan_eval_config(self, task: str, cost: str = "latent") -> PlanEvalConfig:
        """The eval-plan settings the plan stages run ``task`` with (``cost``: the planner's), checked by
        :class:`~vtdata.eval.plan_config.PlanEvalConfig` and :class:`~vtwm.cem.CEMConfig` themselves."""
        from vtdata.eval.plan_config import PlanEvalConfig
        from vtwm.cem import CEMConfig, CEMError

        try:
            cem = CEMConfig(population=self.population, iterations=self.iterations, horizon=self.horizon,
                            hand_init=self.hand_init, hand_constant=self.hand_constant, init_std=self.init_std,
                            bound=self.bound, noise_beta=self.noise_beta)  # fmt: skip
        except CEMError as error:
            raise VtdataError(str(error)) from None
        return PlanEvalConfig(
            task=task, trials=self.trials, protocol="paper", cem=cem, threads=self.threads, cost=cost,
            workers=self.workers, subgoal_every=self.subgoal_every, phase_subgoals=self.phase_subgoals,
            action_scale=self.action_scale, object_tolerance=self.object_tolerance,
            place_tolerance=self.place_tolerance, mpc=self.mpc, wrist_weight=self.wrist_weight,
            wrist_angle_unit=self.wrist_angle_unit, first_spread=self.first_spread, grasp_spread=self.grasp_spread,
            release_spread=self.release_spread, redemo_distance=self.redemo_distance,
            final_success=self.final_success,
        )  # fmt: skip


_OPTION_PART = re.compile(
    r"hand-(?:hold|goal)|hand-constant|constant|every-[0-9.e+-]+?s(?=-|$)|phases(?=-|$)|scale-[a-z]+|touch-cost|mpc"
    r"|final-success"
    r"|(?:std|bound|first|grasp|release|noise|wrist|angle)-[0-9.]+(?:e[+-][0-9]+)?(?=-|$)|(?:population|iterations|horizon|wm|sampling|continue)-[0-9]+(?=-|$)|token(?:-vision)?(?:-tactile)?(?=-|$)"
    r"|(?:objects|place|redemo)-[0-9.]+(?:e[+-][0-9]+)?m(?=-|$)"
)


def option_parts(folder: Path) -> frozenset[str]:
    """The planning options a plan folder was run with, from its name (``plan-hand-goal-constant-scale-task``
    -> {hand-goal, constant, scale-task}; ``plan``, the paper's: none): the inverse of :attr:`Study.options`,
    which names the folders."""
    return frozenset(_OPTION_PART.findall(folder.name.removeprefix("plan")))
