"""Hand presets: the power preset and the pinch preset that grasps small objects."""

import mujoco
import numpy as np
import pytest

from teleop.action import Action
from teleop.env import EnvConfig, SimEnv
from teleop.errors import InvalidName
from teleop.hand import HandController
from teleop.tasks.base import Task, TaskConfig

HALF = 0.02


class _CubeOnTable(Task):
    """A 4 cm cube in front of the robot, for the grasp test only (not a registered task)."""

    name = "cube_on_table"
    description = "test scene"
    instruction = "grasp the cube"
    object_names = ("cube",)
    hand_preset = "pinch"

    @classmethod
    def default_config(cls) -> TaskConfig:
        return TaskConfig()

    def build(self, spec: mujoco.MjSpec) -> None:
        body = spec.worldbody.add_body(name="cube", pos=[0.55, 0.0, HALF])
        body.add_freejoint()
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[HALF] * 3, mass=0.05, friction=[1.2, 0.01, 0.001])

    def reset(self, model, data, rng) -> None:
        self.set_object_pose(data, 0, np.array([0.55, 0.0, HALF]), np.array([1.0, 0.0, 0.0, 0.0]))

    def success(self, model, data) -> bool:
        return False


def test_hand_moves_smoothly_and_at_a_bounded_rate():
    hand = HandController(0.6, np.full(16, -2.0), np.full(16, 2.0))
    states = [hand.state]
    for _ in range(30):
        hand.step(1.0, 1 / 30)
        states.append(hand.state)
    steps = np.diff(states)
    assert np.all(steps >= 0) and steps.max() <= (1 / 30) / 0.6 + 1e-9
    assert states[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(hand.targets(), hand.closed)
    with pytest.raises(InvalidName, match="pinch, power"):
        HandController(0.6, np.zeros(16), np.ones(16), preset="claw")


def test_pinch_swings_fingers_back_before_curling_them():
    """Opening a pinch first turns index and middle about their base (medial joints still), so the
    medial links do not press down on a held object."""
    hand = HandController(0.6, np.full(16, -3.0), np.full(16, 3.0), preset="pinch")
    hand.reset(1.0)
    closed = hand.targets()
    hand.reset(0.5)
    half = hand.targets()
    medial = [2, 6]  # index and middle medial joints
    np.testing.assert_allclose(half[medial], closed[medial])
    assert np.all(half[[1, 5]] < closed[[1, 5]] - 0.3)  # the base joints have opened
    hand.reset(0.0)
    np.testing.assert_allclose(hand.targets(), hand.open)


def test_pinch_preset_lifts_a_cube():
    env = SimEnv(_CubeOnTable(), EnvConfig(render_camera=False, render_tactile=False))
    frame = env.reset(0)
    quat = env.wrist.target_quat.copy()
    # where the pinch closes, relative to the wrist
    env.wrist.set_target(np.array([0.45, 0.2, 0.3]), quat)
    for _ in range(60):
        frame = env.step(Action.hold(0.6))
    centre = 0.5 * (frame.fingertip_pos[0] + 0.5 * (frame.fingertip_pos[1] + frame.fingertip_pos[2]))
    offset = centre - frame.wrist_pos
    frame = env.reset(0)
    wrist = frame.env_state[:3] - offset + np.array([0.0, 0.0, 0.005])
    up, lift = np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, 0.12])
    for target, hand, steps in ((wrist + up, 0.0, 50), (wrist, 0.0, 40), (wrist, 1.0, 30), (wrist + lift, 1.0, 45)):
        env.wrist.set_target(target, quat)
        for _ in range(steps):
            frame = env.step(Action.hold(hand))
    assert frame.env_state[2] - HALF > 0.09, "the cube was not lifted"
    assert frame.tactile_force[0] > 0.5 and frame.tactile_force[3] > 0.5  # thumb and index pads hold it
    env.close()
