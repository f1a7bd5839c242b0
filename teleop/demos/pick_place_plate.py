"""Scripted pick and place: pinch the fruit, set it down in the middle of the plate."""

from __future__ import annotations

import numpy as np

from teleop.demos.grasp import GraspPlan, PickPlaceDemonstrator
from teleop.env import Frame

FRUIT_RADIUS, FRUIT_HALF, PLATE_HALF = 0.026, 0.03, 0.005


class PickPlacePlateDemonstrator(PickPlaceDemonstrator):
    """Modes: ``success``; ``miss`` (closes above the fruit); ``drop`` (lets it fall on the way);
    ``misalign`` (sets it down past the plate's edge)."""

    failure_modes = ("miss", "drop", "misalign")
    misalign_offset = 0.12

    def grasp(self, frame: Frame) -> GraspPlan:
        fruit = frame.env_state[:3].astype(np.float64)
        return GraspPlan(obj=0, centre=fruit, width=2 * FRUIT_RADIUS)

    def place(self, frame: Frame) -> np.ndarray:
        plate = frame.env_state[7:10].astype(np.float64)
        return plate + np.array([0.0, 0.0, PLATE_HALF + FRUIT_HALF])
