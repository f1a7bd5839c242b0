"""The demonstrator run again from a trial gone astray (``eval-plan --redemo-distance``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from teleop.demos.milestones import demonstrate
from teleop.demos.registry import load
from teleop.env import EnvConfig, SimEnv
from vtdata.errors import VtdataError
from vtdata.eval.plan import run_trial
from vtdata.eval.plan_config import MAX_REDEMOS, PlanEvalConfig
from vtdata.eval.planners import Planner
from vtwm.cem import ActionScale, CEMConfig, CEMResult

STEPS = 40 * 30  # 40 s of 30 Hz control


@pytest.fixture(scope="module")
def env():
    env = SimEnv("stack_cubes", EnvConfig(render_camera=False, render_tactile=False))
    yield env
    env.close()


def _cube(frame) -> np.ndarray:
    return frame.env_state[:3].astype(np.float64)


def test_the_stack_demonstrator_sees_when_it_already_holds_the_cube(env):
    demo = demonstrate(env, seed=10_001, max_steps=STEPS, phase_ends=True)
    by_phase = {m.phase: m for m in demo.subgoals}
    demonstrator = load("stack_cubes", "success", env.config.ctrl_dt, seed=0)
    grasp = demonstrator.grasp(demo.start.frame)
    assert not demonstrator.holds(demo.start.frame, grasp)  # open hand, cube on the table
    assert not demonstrator.holds(by_phase["descend"].frame, grasp)  # around it, not closed yet
    lifted = by_phase["lift"].frame
    assert demonstrator.holds(lifted, demonstrator.grasp(lifted))
    retreat = by_phase["retreat"].frame  # let go on the yellow cube, the hand open above it
    assert not demonstrator.holds(retreat, demonstrator.grasp(retreat))


def test_from_a_held_cube_the_demonstrator_lifts_and_places_it_without_letting_go_first(env):
    demo = demonstrate(env, seed=10_001, max_steps=STEPS, phase_ends=True)
    lifted = next(m for m in demo.subgoals if m.phase == "lift")
    again = demonstrate(env, seed=10_001, max_steps=STEPS, phase_ends=True, state=lifted.state)
    assert again.start.phase == "now"
    assert again.phases[0] == "lift" and "approach" not in again.phases and "grasp" not in again.phases
    assert again.success


def test_from_a_pushed_cube_the_demonstrator_grasps_it_where_it_lies(env):
    """The cube moved 4 cm before the grasp: the new demonstration's grasp is around the cube there."""
    demo = demonstrate(env, seed=10_001, max_steps=STEPS, phase_ends=True)
    approach = next(m for m in demo.subgoals if m.phase == "approach")
    frame = env.restore(approach.state, observe=False) or approach.frame
    pose = frame.env_state[:7].astype(np.float64)
    moved = pose[:3] + np.array([0.04, 0.0, 0.0])
    env.task.set_object_pose(env.data, 0, moved, pose[3:])
    again = demonstrate(env, seed=10_001, max_steps=STEPS, phase_ends=True, state=env.snapshot())
    old_grasp = next(m for m in demo.subgoals if m.phase == "grasp")
    new_grasp = next(m for m in again.subgoals if m.phase == "grasp")
    in_hand = [_cube(m.frame) - m.frame.wrist_pos for m in (old_grasp, new_grasp)]
    assert np.linalg.norm(in_hand[1] - in_hand[0]) < 0.01  # pinched as the first time, where it was put
    shift = new_grasp.frame.wrist_pos - old_grasp.frame.wrist_pos
    assert abs(shift[0] - 0.04) < 0.015 and abs(shift[1]) < 0.015  # the wrist followed the cube
    assert again.success


def test_from_a_hand_closed_on_nothing_the_demonstrator_lets_go_and_grasps_the_cube_where_it_rests(env):
    missed = demonstrate(env, seed=10_001, max_steps=STEPS, mode="miss", phase_ends=True)
    closed = next(m for m in missed.subgoals if m.phase == "grasp")  # the pinch closed above the cube
    assert closed.frame.hand_state > 0.9
    again = demonstrate(env, seed=10_001, max_steps=STEPS, phase_ends=True, state=closed.state)
    assert again.phases[:3] == ["let_go", "approach", "descend"]
    assert again.success


class _Encoder:
    """What run_trial asks of a LiveEncoder, with nothing to learn: every latent is 0."""

    def reset(self) -> None:
        return None

    def encode(self, frame) -> tuple[torch.Tensor, None]:
        return torch.zeros(1, 1), None

    def encode_scene(self, image) -> torch.Tensor:
        return torch.zeros(1, 1)


class _PushingPlanner(Planner):
    """Holds the wrist still, and every call moves the cube ``push`` further along x (a plan that keeps
    knocking it away)."""

    name = "pushing"

    def __init__(self, env: SimEnv, push: float) -> None:
        scale = ActionScale(np.full(3, 0.01), np.full(3, 0.05), 5)
        super().__init__(scale, CEMConfig(horizon=2))
        self.env, self.push = env, push

    def plan(self, obs, goal, horizon, seed, hand=None, spread=1.0) -> CEMResult:
        pose = self.env.task.environment_state(self.env.data)[:7].astype(np.float64)
        self.env.task.set_object_pose(self.env.data, 0, pose[:3] + np.array([self.push, 0.0, 0.0]), pose[3:])
        actions = torch.zeros(horizon, 7)
        actions[:, -1] = -1.0  # the hand open
        return CEMResult(actions, 0.0)


def _trial(push: float, redemo: float | None) -> dict:
    env = SimEnv("stack_cubes", EnvConfig(render_tactile=False, camera_height=48, camera_width=80))
    cfg = PlanEvalConfig(task="stack_cubes", attempts=1, redemo_distance=redemo, max_demo_seconds=40.0,
                         cem=CEMConfig(horizon=2))  # fmt: skip
    try:
        return run_trial(env, _Encoder(), _PushingPlanner(env, push), 10_001, cfg)  # type: ignore[arg-type]
    finally:
        env.close()


def test_a_trial_that_pushes_the_cube_away_gets_subgoals_from_where_it_lies_a_bounded_number_of_times():
    still = _trial(push=0.0, redemo=0.5)  # the cube stays within 50 cm of the demonstrator's: no new subgoals
    assert still["redemos"] == 0 and [r["phase"] for r in still["subgoals"]] == ["lift", "retreat"]
    pushed = _trial(push=0.05, redemo=0.03)
    assert pushed["redemos"] == MAX_REDEMOS
    flagged = [r for r in pushed["subgoals"] if r.get("redemo")]
    assert len(flagged) == MAX_REDEMOS and all(r["object_distance_m"] > 0.03 for r in flagged)
    assert [r["phase"] for r in pushed["subgoals"]] == ["lift"] * (MAX_REDEMOS + 1) + ["retreat"]
    off = _trial(push=0.05, redemo=None)  # the paper's way: the old subgoals, however far the cube went
    assert off["redemos"] == 0 and len(off["subgoals"]) == 2


def test_redemo_distance_is_checked():
    with pytest.raises(VtdataError, match=r"--redemo-distance must be > 0 \[m\]"):
        PlanEvalConfig(redemo_distance=0.0)
    with pytest.raises(VtdataError, match=r"--goal demo"):
        PlanEvalConfig(redemo_distance=0.03, goal="dataset", goal_dataset="x")


@pytest.mark.parametrize("yaw", [0.0, 0.3, -0.6, 1.2])
def test_a_fallen_cubes_grasp_yaw_is_the_turn_of_its_faces_whichever_rests_below(yaw):
    """cube_yaw: a cube turned by ``yaw`` about world z gives the same grasp yaw (folded into a quarter
    turn) on its bottom face and after falling onto a side (a quarter turn about its x or y axis first)."""
    import mujoco

    from teleop.demos.grasp import fold_turn
    from teleop.demos.stack_cubes import cube_yaw

    def turned(side: np.ndarray) -> np.ndarray:
        z, q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]), np.zeros(4)
        mujoco.mju_mulQuat(q, z, side)
        return q

    half = np.sqrt(0.5)
    for side in ([1.0, 0.0, 0.0, 0.0], [half, half, 0.0, 0.0], [half, 0.0, half, 0.0]):
        got = cube_yaw(turned(np.array(side)))
        assert abs(fold_turn(got - yaw, 4)) < 1e-6, (side, got)
