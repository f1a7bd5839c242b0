import logging

import mujoco
import numpy as np
import pytest

from teleop import robot as rb
from teleop.action import Action
from teleop.errors import InvalidAction
from teleop.ik import IKConfig, WristController


@pytest.fixture(scope="module")
def controller():
    return WristController(rb.build_ik_spec().compile(), IKConfig())


def test_ik_follows_a_moving_target_within_2mm(controller):
    controller.reset(rb.ARM_HOME)
    start = controller.target_pos.copy()
    quat = controller.target_quat.copy()
    dt = 1.0 / 30.0
    errors = []
    for k in range(150):  # a 6 cm circle at 0.1 m/s
        t = k * dt
        offset = 0.06 * np.array(
            [np.cos(2 * np.pi * t / 4) - 1, np.sin(2 * np.pi * t / 4), 0.3 * np.sin(np.pi * t / 2)]
        )
        controller.set_target(start + offset, quat)
        controller.solve(dt)
        if k >= 10:
            errors.append(controller.position_error())
    assert max(errors) < 0.002, f"max IK tracking error {max(errors) * 1000:.2f} mm"


def test_simulated_wrist_tracks_the_commanded_pose(push_env):
    push_env.reset(3)
    for _ in range(60):
        frame = push_env.step(Action.from_array([0.0015, 0.001, -0.001, 1, 0, 0, 0, 0]))
    err = np.linalg.norm(frame.wrist_pos - push_env.wrist.target_pos)
    assert err < 0.01, f"physical wrist lags the target by {err * 1000:.1f} mm"


def test_out_of_workspace_target_is_clamped_with_warning(push_env, caplog):
    push_env.reset(1)
    with caplog.at_level(logging.WARNING, logger="teleop.ik"):
        for _ in range(20):
            frame = push_env.step(Action.from_array([0.5, 0.0, 0.5, 1, 0, 0, 0, 0]))  # 50 cm per step
    assert any("outside the workspace" in r.message for r in caplog.records)
    high = np.asarray(push_env.config.ik.workspace_high)
    assert np.all(push_env.wrist.target_pos <= high + 1e-9)
    assert all(
        np.all(np.isfinite(v)) for v in (frame.wrist_pos, frame.wrist_quat, frame.arm_q, frame.hand_q, frame.env_state)
    )


def test_rotation_delta_rotates_the_target(controller):
    controller.reset(rb.ARM_HOME)
    q0 = controller.target_quat.copy()
    dq = np.zeros(4)
    mujoco.mju_axisAngle2Quat(dq, np.array([0.0, 0.0, 1.0]), 0.2)
    controller.apply_delta(np.zeros(3), dq)
    diff = np.zeros(3)
    mujoco.mju_subQuat(diff, controller.target_quat, q0)
    assert np.linalg.norm(diff) == pytest.approx(0.2, abs=1e-6)


@pytest.mark.parametrize(
    ("values", "fragment"),
    [
        ([0.0] * 7, "shape (8,)"),
        ([0, 0, 0, 0, 0, 0, 0, 0.5], "zero norm"),
        ([np.nan, 0, 0, 1, 0, 0, 0, 0.5], "non-finite values in ['dx']"),
        ([0, 0, 0, 1, 0, 0, 0, 1.7], "outside [0, 1]"),
    ],
)
def test_bad_actions_are_rejected_with_a_clear_message(values, fragment):
    with pytest.raises(InvalidAction, match=None) as info:
        Action.from_array(values)
    assert fragment in str(info.value)


def test_the_lean_solve_is_mink_solve_ik_exactly(push_env):
    """The wrist IK's specialized assembly gives mink's own solution, step after step."""
    from teleop.ik import WristController
    from teleop.robot import ARM_HOME, build_ik_spec

    model = build_ik_spec().compile()
    lean, ref = WristController(model, push_env.config.ik), WristController(model, push_env.config.ik)
    rng = np.random.default_rng(3)
    q0 = ARM_HOME + rng.normal(0, 0.05, 7)
    for c in (lean, ref):
        c.reset(q0, posture=ARM_HOME)
    for k in range(120):  # wander, with fast bursts that hit the velocity limits
        dpos = rng.normal(0, 0.004 if k % 30 else 0.06, 3)
        rot = rng.normal(0, 0.02, 3)
        dquat = np.concatenate(
            [[np.cos(np.linalg.norm(rot) / 2)], np.sin(np.linalg.norm(rot) / 2) * rot / np.linalg.norm(rot)]
        )
        for c in (lean, ref):
            c.apply_delta(dpos, dquat)
        np.testing.assert_allclose(lean.solve(1 / 30), ref.solve_with_mink(1 / 30), rtol=0, atol=1e-12)
