"""Scripted cube stacking: pinch the blue cube, set it on the yellow one."""

from __future__ import annotations

import numpy as np

from teleop.demos.grasp import GraspPlan, PickPlaceDemonstrator, face_yaw, fold_turn
from teleop.env import Frame
from teleop.tasks.base import body_axis

BLUE_HALF, YELLOW_HALF = 0.025, 0.03


def cube_yaw(quat: np.ndarray) -> float:
    """The wrist yaw whose pads meet two faces of a cube squarely, whichever face it rests on [rad]: the
    turn about world z of one of its horizontal axes, folded into a quarter turn (for a cube resting
    on its bottom face, :func:`face_yaw`; a cube that fell onto a side is turned about a horizontal axis)."""
    axes = [body_axis(quat, k) for k in range(3)]  # the cube's x, y, z axes in world coordinates
    up = int(np.argmax([abs(a[2]) for a in axes]))
    if up == 2:
        return face_yaw(quat)
    side = axes[(up + 1) % 3]
    return fold_turn(float(np.arctan2(side[1], side[0])), 4)


class StackCubesDemonstrator(PickPlaceDemonstrator):
    """Modes: ``success``; ``miss`` (closes above the blue cube); ``drop`` (lets it fall on the way);
    ``misalign`` (sets it down 5 cm off centre,
    so it tips off the yellow cube's edge)."""

    failure_modes = ("miss", "drop", "misalign")
    misalign_offset = 0.05
    # Opening drags the cube ~2 cm toward the fingers; the default shift (2.2 cm to the thumb side,
    # pressed 4 mm down) left it pinched on some seeds, so it was carried up and tipped off (8 of
    # seeds 10000-10009 succeeded). Half the shift, set down without pressing: 10 of 10, and 30 of 30
    # over seeds 0-9, 10000-10019 (README, "stack_cubes' demonstrator").
    release_shift = 0.011
    release_clearance = 0.0

    def grasp(self, frame: Frame) -> GraspPlan:
        blue = frame.env_state[:3].astype(np.float64)
        # turn the wrist with the cube, so the pads meet two of its faces squarely
        return GraspPlan(obj=0, centre=blue, width=2 * BLUE_HALF, yaw=cube_yaw(frame.env_state[3:7]))

    def place(self, frame: Frame) -> np.ndarray:
        yellow = frame.env_state[7:10].astype(np.float64)
        return yellow + np.array([0.0, 0.0, YELLOW_HALF + BLUE_HALF])
