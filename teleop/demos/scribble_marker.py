"""Scripted scribbling: take the marker out of its cup, press the nib onto the paper, zigzag."""

from __future__ import annotations

import numpy as np

from teleop.demos.base import Waypoint
from teleop.demos.grasp import GraspPlan, PickPlaceDemonstrator, face_yaw
from teleop.env import Frame
from teleop.tasks.base import up_axis

MARKER_HALF_WIDTH, MARKER_HALF, NIB_LENGTH = 0.014, 0.06, 0.01


class ScribbleMarkerDemonstrator(PickPlaceDemonstrator):
    """Modes: ``success``; ``miss`` (closes above the marker); ``drop`` (lets it fall on the way to
    the paper); ``hover`` (scribbles 1.5 cm above the paper, leaving no ink)."""

    failure_modes = ("miss", "drop", "hover")
    carry_clearance = 0.05
    release_shift = 0.0
    straighten = True
    press = 0.008  # how far the nib is pushed into the paper [m]
    draw_speed = 0.05  # [m/s]

    def grasp(self, frame: Frame) -> GraspPlan:
        marker = frame.env_state[:3].astype(np.float64)
        centre = marker + np.array([0.0, 0.0, MARKER_HALF - 0.02])
        return GraspPlan(obj=0, centre=centre, width=2 * MARKER_HALF_WIDTH, yaw=face_yaw(frame.env_state[3:7]))

    def held_point(self, frame: Frame) -> np.ndarray:
        """The nib's tip [m]."""
        marker = frame.env_state[:7].astype(np.float64)
        return marker[:3] - up_axis(marker[3:7]) * (MARKER_HALF + NIB_LENGTH)

    def place(self, frame: Frame) -> np.ndarray:
        """Where the first stroke starts: near the paper's centre, on its surface."""
        paper = frame.env_state[7:10].astype(np.float64)
        return paper + np.array([-0.02 + self.rng.normal(0.0, 0.005), -0.03 + self.rng.normal(0.0, 0.005), 0.0005])

    def at_target(self, offset: np.ndarray, q: np.ndarray) -> list[Waypoint]:
        """Touch down, draw four strokes of about 6 cm in a zigzag, lift the marker out of the view."""
        rng = self.rng
        depth = -self.press if self.mode != "hover" else 0.015
        start = self.target - offset + np.array([0.0, 0.0, depth])
        strokes = [start]
        for k in range(4):
            length = rng.uniform(0.055, 0.065) * (1 if k % 2 == 0 else -1)
            strokes.append(strokes[-1] + np.array([rng.normal(0.0, 0.003), length, 0.0]))
            if k < 3:
                strokes.append(strokes[-1] + np.array([rng.uniform(0.011, 0.015), 0.0, 0.0]))
        speed = self.draw_speed * rng.uniform(0.9, 1.1)
        up = np.array([0.0, 0.0, 1.0])
        return [
            Waypoint(start, q, 1.0, speed=self.place_speed, hold=0.2, phase="lower"),
            *[Waypoint(p, q, 1.0, speed=speed, phase="draw") for p in strokes[1:]],
            Waypoint(strokes[-1] + 0.08 * up, q, 1.0, speed=0.1, phase="retreat"),
            Waypoint(
                np.array([0.4, strokes[-1][1], 0.35]), q, 1.0, speed=0.2, hold=0.3, phase="retreat"
            ),  # out of the view
        ]
