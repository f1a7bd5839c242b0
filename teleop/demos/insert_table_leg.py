"""Scripted table-leg insertion: pinch the leg near its top, lower its end into the socket."""

from __future__ import annotations

import numpy as np

from teleop.demos.grasp import GraspPlan, PickPlaceDemonstrator, face_yaw, squaring_turn
from teleop.env import Frame
from teleop.tasks.base import up_axis

LEG_HALF, LEG_HALF_LENGTH, FLOOR = 0.015, 0.05, 0.005


class InsertTableLegDemonstrator(PickPlaceDemonstrator):
    """Modes: ``success``; ``miss`` (closes above the leg); ``drop`` (lets it fall on the way);
    ``misalign`` (comes down 4.5 cm off the hole, onto the socket's rim)."""

    failure_modes = ("miss", "drop", "misalign")
    misalign_offset = 0.045
    place_speed = 0.04
    release_shift = 0.0  # the hole holds it where it is
    straighten = True

    def grasp(self, frame: Frame) -> GraspPlan:
        leg = frame.env_state[:3].astype(np.float64)
        centre = leg + np.array([0.0, 0.0, LEG_HALF_LENGTH - 0.02])
        return GraspPlan(obj=0, centre=centre, width=2 * LEG_HALF, yaw=face_yaw(frame.env_state[3:7]))

    def held_point(self, frame: Frame) -> np.ndarray:
        """The leg's lower end, wherever the grip has tilted it [m]."""
        leg = frame.env_state[:7].astype(np.float64)
        return leg[:3] - up_axis(leg[3:7]) * LEG_HALF_LENGTH

    def place_turn(self, frame: Frame) -> float:
        """Square the leg with the hole: the smallest turn between their yaws (4-fold symmetric)."""
        return squaring_turn(frame.env_state[10:14], frame.env_state[3:7], 4)

    def place(self, frame: Frame) -> np.ndarray:
        socket = frame.env_state[7:10].astype(np.float64)
        return socket + np.array([0.0, 0.0, FLOOR])
