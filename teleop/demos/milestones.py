"""A task's planning episode, taken from its scripted demonstrator run from the trial's seed.

The task declares it (:class:`teleop.tasks.base.PlanningEpisode`): where a trial starts (the
demonstrator's state as a named phase begins: hovering above the button, object in grasp) and the
subgoals it plans through (the demonstrator's frame as each named phase ends). This module runs the
demonstrator once and keeps those moments, with the simulator's state at each, so a planner can be
started there and judged against what the demonstrator reached.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop.demos.base import DONE
from teleop.demos.registry import load
from teleop.env import Frame, SimEnv, SimState
from teleop.errors import TeleopError


@dataclass
class Milestone:
    """One moment of the demonstration.

    Attributes:
        phase: The phase it ends (a subgoal) or begins (the start).
        frame: What was observed then (scene image, wrist pose, object poses).
        state: The simulation state then (see :meth:`teleop.env.SimEnv.restore`).
        step: Control steps since the reset.
    """

    phase: str
    frame: Frame
    state: SimState
    step: int


@dataclass
class Demonstration:
    """A trial's planning episode: where it starts, the subgoals in order, and whether the demonstrator
    itself succeeded from this seed."""

    start: Milestone
    subgoals: list[Milestone]
    success: bool
    phases: list[str]


def demonstrate(
    env: SimEnv,
    seed: int,
    max_steps: int,
    mode: str = "success",
    every: int = 0,
    phase_ends: bool = False,
    state: SimState | None = None,
) -> Demonstration:
    """Run the task's demonstrator from ``seed`` (for at most ``max_steps`` control steps) and keep the
    moments its planning episode names; with ``every`` > 0, also an intermediate subgoal whenever
    ``every`` control steps have passed since the start or the previous subgoal (named
    ``<phase>+<step>``), so that no subgoal is further than that from the previous one; with
    ``phase_ends``, also one as each phase of the demonstrator ends (named by the phase), up to the
    planning episode's last subgoal, so that no subgoal spans a phase change (where the hand's command
    changes: a subgoal that takes the end of a descent and the closing of the hand together closes it
    before the wrist is down). With ``state``, the demonstrator starts there instead of at the reset
    (a trial gone astray: what would it do from here?), and the start is that moment (phase ``now``).

    Raises:
        TeleopError: The demonstrator never reached a phase the planning episode names.
    """
    plan = env.task.planning
    demo = load(env.task.name, mode, env.config.ctrl_dt, seed=seed)
    if state is None:
        frame = env.reset(seed)
        start = Milestone("reset", frame, env.snapshot(), 0) if plan.start is None else None
    else:
        restored = env.restore(state)
        assert restored is not None  # (observed: restore renders by default)
        frame = restored
        # the demonstrator steers from the wrist it sees; a target left below a pressing hand would
        # offset all it commands, so the target starts at the wrist, as at a reset
        env.wrist.set_target(frame.wrist_pos.astype(np.float64), frame.wrist_quat.astype(np.float64))
        start = Milestone("now", frame, env.snapshot(), 0)
    demo.reset(frame)
    wanted = list(plan.subgoals)
    subgoals: list[Milestone] = []
    phases: list[str] = []

    def ended(name: str, step: int) -> None:  # `frame` is the last of phase `name`
        if start is None or not wanted:
            return
        declared = wanted[0] == name
        if not declared and not (phase_ends and name != DONE):
            return
        if phase_ends and subgoals and subgoals[-1].step == step and "+" in subgoals[-1].phase:
            subgoals.pop()  # an intermediate subgoal at this very frame: it is this one
        subgoals.append(Milestone(wanted.pop(0) if declared else name, frame, env.snapshot(), step))

    for step in range(max_steps + 1):
        phase = demo.phase if step < max_steps else DONE  # the phase the next action belongs to
        last = subgoals[-1].step if subgoals else (start.step if start is not None else None)
        if every > 0 and wanted and last is not None and step - last >= every and phase != DONE:
            subgoals.append(Milestone(f"{phase}+{step}", frame, env.snapshot(), step))
        if not phases or phase != phases[-1]:
            if phases:
                ended(phases[-1], step)
            phases.append(phase)
            if start is None and phase == plan.start:
                start = Milestone(phase, frame, env.snapshot(), step)
        if phase == DONE:
            ended(DONE, step)
            break
        action = demo.act(frame)
        assert action is not None  # a demonstrator whose phase is not done still acts
        frame = env.step(action)
    if start is None or wanted:
        missing = [plan.start] if start is None else wanted
        raise TeleopError(
            f"the {env.task.name} demonstrator ({mode}, seed {seed}) never went through phase(s) {missing}; "
            f"its phases: {', '.join(phases)}"
        )
    return Demonstration(start, subgoals, bool(frame.success), phases)
