"""Scripted dish racking: pinch the plate's top rim, lift it from its stand, lower it into a slot."""

from __future__ import annotations

import numpy as np

from teleop.demos.grasp import GraspPlan, PickPlaceDemonstrator, face_yaw, squaring_turn
from teleop.env import Frame

PLATE_RADIUS, PLATE_THICKNESS, BASE_HEIGHT = 0.07, 0.02, 0.01
SLOT_PITCH, SLOTS = 0.04, 3


class RackPlateDemonstrator(PickPlaceDemonstrator):
    """Modes: ``success``; ``miss`` (closes above the plate); ``drop`` (lets it fall on the way);
    ``misalign`` (lowers it 10 cm off the chosen slot, beside the rack)."""

    failure_modes = ("miss", "drop", "misalign")
    misalign_offset = 0.1
    carry_clearance = 0.05
    place_speed = 0.05
    carry_speed = 0.12  # a plate held by its rim swings: carry it slowly
    max_rot_speed = 0.6  # [rad/s]
    release_shift = 0.0  # the slot holds it
    straighten = True
    pinch_squeeze = 0.007  # pinch as if the plate were this much thinner: the closed thumb presses further in [m]

    def grasp(self, frame: Frame) -> GraspPlan:
        plate = frame.env_state[:7].astype(np.float64)
        centre = plate[:3] + np.array([0.0, 0.0, PLATE_RADIUS - 0.025])
        # held by its rim alone, the plate slid down through a pinch set for its true thickness and fell
        # during the carry on 18 of 100 seeds; 7 mm of squeeze: 10 of 100 (drops and misplaced plates)
        width = PLATE_THICKNESS - self.pinch_squeeze
        return GraspPlan(obj=0, centre=centre, width=width, yaw=face_yaw(plate[3:7], symmetry=2))

    def place_turn(self, frame: Frame) -> float:
        """Line the plate's faces up with the slots (both are 2-fold symmetric)."""
        return squaring_turn(frame.env_state[10:14], frame.env_state[3:7], 2)

    def place(self, frame: Frame) -> np.ndarray:
        """A slot's centre, the plate resting on the rack's base; a random slot per episode."""
        rack = frame.env_state[7:14].astype(np.float64)
        yaw = face_yaw(rack[3:7], 1)
        slot = (self.rng.integers(SLOTS) - (SLOTS - 1) / 2) * SLOT_PITCH
        along = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
        return rack[:3] + slot * along + np.array([0.0, 0.0, BASE_HEIGHT + PLATE_RADIUS])
