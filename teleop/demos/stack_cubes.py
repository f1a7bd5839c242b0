"""Scripted cube stacking: pinch the blue cube, set it on the yellow one."""

from __future__ import annotations

import numpy as np

from teleop.demos.grasp import GraspPlan, PickPlaceDemonstrator, face_yaw
from teleop.env import Frame

BLUE_HALF, YELLOW_HALF = 0.025, 0.03


class StackCubesDemonstrator(PickPlaceDemonstrator):
    """Modes: ``success``; ``miss`` (closes above the blue cube); ``drop`` (lets it fall on the way);
    ``misalign`` (sets it down 5 cm off centre,
    so it tips off the yellow cube's edge)."""

    failure_modes = ("miss", "drop", "misalign")
    misalign_offset = 0.05

    def grasp(self, frame: Frame) -> GraspPlan:
        blue = frame.env_state[:3].astype(np.float64)
        # turn the wrist with the cube, so the pads meet two of its faces squarely
        return GraspPlan(obj=0, centre=blue, width=2 * BLUE_HALF, yaw=face_yaw(frame.env_state[3:7]))

    def place(self, frame: Frame) -> np.ndarray:
        yellow = frame.env_state[7:10].astype(np.float64)
        return yellow + np.array([0.0, 0.0, YELLOW_HALF + BLUE_HALF])
