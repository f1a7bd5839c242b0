"""Scripted lampshade insertion: pinch the finial, lower the ring over the post onto the base."""

from __future__ import annotations

import numpy as np

from teleop.demos.grasp import GraspPlan, PickPlaceDemonstrator
from teleop.env import Frame

RING_HEIGHT, FINIAL_RADIUS, FINIAL_HEIGHT = 0.07, 0.021, 0.035
BASE_HEIGHT, POST_HEIGHT = 0.01, 0.06


class InsertLampshadeDemonstrator(PickPlaceDemonstrator):
    """Modes: ``success``; ``miss`` (closes above the finial); ``drop`` (lets the shade fall on the way);
    ``misalign`` (comes down 7.5 cm off the post, beside it on the base's edge)."""

    failure_modes = ("miss", "drop", "misalign")
    misalign_offset = 0.075
    carry_clearance = POST_HEIGHT + 0.03
    place_speed = 0.05
    release_shift = 0.0  # the post keeps the ring in place
    straighten = True

    def grasp(self, frame: Frame) -> GraspPlan:
        shade = frame.env_state[:3].astype(np.float64)
        centre = shade + np.array([0.0, 0.0, RING_HEIGHT + FINIAL_HEIGHT - 0.015])
        return GraspPlan(obj=0, centre=centre, width=2 * FINIAL_RADIUS)

    def place(self, frame: Frame) -> np.ndarray:
        lamp = frame.env_state[7:10].astype(np.float64)
        return lamp + np.array([0.0, 0.0, BASE_HEIGHT])
