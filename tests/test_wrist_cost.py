"""The wrist term (``eval-plan --wrist-weight``): the commanded pose is where the simulated wrist goes, the
error is in reach units, and CEM through it finds the goal's wrist pose."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from teleop.ik import quat_multiply as np_quat_multiply
from vtwm.cem import PLAN_DIM, ActionScale, CEMConfig, CEMError, cem, rotvec_to_quat
from vtwm.wrist_cost import POSITION_UNIT, ROTATION_UNIT, commanded_pose, pose_error, quat_multiply, with_wrist_term

SCALE = ActionScale(np.array([0.01, 0.012, 0.008], np.float32), np.array([0.05, 0.05, 0.08], np.float32), chunk=5)


def test_quat_multiply_is_the_hamilton_product():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, 20, 4))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    ours = quat_multiply(torch.from_numpy(a), torch.from_numpy(b)).numpy()
    np.testing.assert_allclose(ours, [np_quat_multiply(x, y) for x, y in zip(a, b, strict=True)], atol=1e-12)


def test_pose_error_is_in_reach_units():
    pos, quat = torch.zeros(3, 3), torch.tensor([[1.0, 0, 0, 0]] * 3)
    pos[1, 0] = POSITION_UNIT  # 3 cm off
    quat[2] = rotvec_to_quat(torch.tensor([0.0, 0.0, ROTATION_UNIT]))  # turned 30 degrees
    err = pose_error(pos, quat, np.zeros(3), np.array([1.0, 0, 0, 0]))
    torch.testing.assert_close(err, torch.tensor([0.0, 1.0, 1.0]), atol=2e-3, rtol=0)
    flipped = pose_error(pos, -quat, np.zeros(3), np.array([1.0, 0, 0, 0]))  # q and -q: the same rotation
    torch.testing.assert_close(flipped, err)
    ten = pose_error(pos, quat, np.zeros(3), np.array([1.0, 0, 0, 0]), rotation_unit=math.radians(10))
    torch.testing.assert_close(ten, torch.tensor([0.0, 1.0, 3.0]), atol=6e-3, rtol=0)  # 30 degrees: 3 units of 10


def test_commanded_pose_composes_the_plan_in_the_world_frame():
    plan = torch.zeros(1, 3, PLAN_DIM)
    plan[0, :, 0] = 1.0  # +1 std in x per step
    plan[0, 0, 5] = 2.0  # first step: yaw by 2 stds
    start_quat = rotvec_to_quat(torch.tensor([0.3, 0.0, 0.0])).numpy()
    pos, quat = commanded_pose(plan, SCALE, np.array([0.5, 0.0, 0.3]), start_quat)
    np.testing.assert_allclose(pos[0].numpy(), [0.5 + 3 * 0.01, 0.0, 0.3], atol=1e-6)
    want = np_quat_multiply(rotvec_to_quat(torch.tensor([0.0, 0.0, 0.16])).numpy(), start_quat)  # world frame: left
    np.testing.assert_allclose(quat[0].numpy(), want, atol=1e-6)
    with pytest.raises(CEMError, match=r"\(P, H, 7\)"):
        commanded_pose(torch.zeros(3, PLAN_DIM), SCALE, np.zeros(3), np.array([1.0, 0, 0, 0]))


def test_commanded_pose_is_where_the_simulated_wrist_goes(fast_push_env):
    """IK tracks the commanded target: executing a plan moves the palm to its commanded pose."""
    env = fast_push_env
    frame = env.reset(seed=3)
    plan = torch.zeros(1, 6, PLAN_DIM)
    plan[0, :, :6] = torch.tensor([1.5, -1.0, -1.0, 1.0, -1.0, 1.5])  # 9/6/5 cm, about 14 degrees
    plan[0, :, 6] = -1.0
    pos, quat = commanded_pose(plan, SCALE, frame.wrist_pos, frame.wrist_quat)
    for step in SCALE.to_chunks(plan[0]):
        for action in step:
            frame = env.step(action.numpy().astype(np.float64))
    hold = np.array([0, 0, 0, 1.0, 0, 0, 0, 0.0])
    for _ in range(10):  # let the arm settle on the last target
        frame = env.step(hold)
    moved = np.linalg.norm(frame.wrist_pos - env.reset(seed=3).wrist_pos)
    err = float(pose_error(pos, quat, frame.wrist_pos, frame.wrist_quat)[0])
    assert moved > 0.08 and err < 0.25, (moved, err)  # within 0.75 cm and 7.5 degrees together


def test_cem_through_the_wrist_term_finds_the_goal_pose():
    start = (np.array([0.5, 0.0, 0.4]), np.array([1.0, 0.0, 0.0, 0.0]))
    target = torch.zeros(1, 6, PLAN_DIM)
    target[0, :, :6] = torch.tensor([1.0, 0.5, -0.5, 0.0, 0.0, 1.0])
    goal = tuple(t[0].numpy() for t in commanded_pose(target, SCALE, *start))
    flat = lambda plan: torch.zeros(plan.shape[0])  # noqa: E731  (a model that imagines nothing: copy-last)
    cost = with_wrist_term(flat, SCALE, 1.0, start, goal)
    assert float(cost(target)[0]) < 1e-2
    zero = float(cost(torch.zeros(1, 6, PLAN_DIM))[0])
    result = cem(cost, PLAN_DIM, CEMConfig(horizon=6, iterations=10, seed=0))
    assert result.cost < 0.1 * zero, (result.cost, zero)
    with pytest.raises(CEMError, match="wrist weight must be > 0"):
        with_wrist_term(flat, SCALE, 0.0, start, goal)
    with pytest.raises(CEMError, match=r"rotation unit must be > 0 \[rad\]"):
        with_wrist_term(flat, SCALE, 1.0, start, goal, rotation_unit=0.0)
    assert math.isclose(float(with_wrist_term(flat, SCALE, 2.0, start, goal)(target)[0]), 2 * float(cost(target)[0]))


def test_planners_add_the_wrist_term_only_when_asked(tmp_path):
    from vtdata.errors import VtdataError
    from vtdata.eval.plan import PlanEvalConfig, make_planner
    from vtdata.eval.planners import Goal, Observation

    with pytest.raises(VtdataError, match="--wrist-weight must be >= 0"):
        PlanEvalConfig(wrist_weight=-1.0)
    for bad in (0.0, 200.0):
        with pytest.raises(VtdataError, match=r"--wrist-angle-unit must be in \(0, 180\] \[deg\]"):
            PlanEvalConfig(wrist_angle_unit=bad)
    cfg = PlanEvalConfig(wrist_weight=1.0, cem=CEMConfig(horizon=4, iterations=5, seed=0))
    planner = make_planner("copy-last", cfg, tmp_path, SCALE)
    assert planner.wrist_weight == 1.0
    vision = torch.zeros(1, 4, 8)
    start = (np.array([0.5, 0.0, 0.4]), np.array([1.0, 0.0, 0.0, 0.0]))
    goal = Goal(torch.ones(4, 8), np.array([0.53, 0.02, 0.38]), np.zeros((1, 3)), wrist_quat=start[1])
    obs = Observation(vision, None, torch.zeros(0, 5, 8), None, start)
    result = planner.plan(obs, goal, 4, seed=0)
    pos, _ = commanded_pose(result.actions[None], SCALE, *start)
    assert np.linalg.norm(pos[0].numpy() - goal.wrist_pos) < 0.01  # copy-last alone has nothing to choose by
    paper = make_planner("copy-last", PlanEvalConfig(cem=cfg.cem), tmp_path, SCALE)
    assert paper.wrist_weight == 0.0 and float(paper.cost(obs, goal)(torch.zeros(2, 4, PLAN_DIM)).std()) == 0.0
    with pytest.raises(ValueError, match="wrist pose now"):
        planner.cost(Observation(vision, None, torch.zeros(0, 5, 8)), goal)
    # --wrist-angle-unit 10: a plan that only turns the wrist costs three times what it does under 30 degrees
    turned = dataclasses.replace(goal, wrist_pos=start[0])
    turning = torch.zeros(1, 4, PLAN_DIM)
    turning[0, :, 5] = 1.0
    assert planner.wrist_angle_unit == ROTATION_UNIT
    strict = make_planner("copy-last", dataclasses.replace(cfg, wrist_angle_unit=10.0), tmp_path, SCALE)
    assert math.isclose(strict.wrist_angle_unit, math.radians(10))
    plans = torch.cat([turning, torch.zeros(1, 4, PLAN_DIM)])  # turning, and staying where the goal is
    terms = [float((c := p.cost(obs, turned)(plans))[0] - c[1]) for p in (strict, planner)]  # the wrist terms
    assert terms[1] > 0 and math.isclose(terms[0], 3 * terms[1], rel_tol=1e-4), terms
