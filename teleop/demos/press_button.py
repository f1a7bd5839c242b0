"""Scripted button press with the middle fingertip's pad."""

from __future__ import annotations

import mujoco
import numpy as np

from teleop.demos.base import Demonstrator, Waypoint
from teleop.env import Frame

# Palm down, fingers toward +x, slightly curled: the middle pad faces the table.
PRESS_QUAT = np.zeros(4)
mujoco.mju_mat2Quat(PRESS_QUAT, np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]).ravel())
PRESS_HAND = 0.2
# Middle tactile site relative to the wrist in that pose [m] (the site is the capsule centre).
TIP_OFFSET = np.array([0.069, 0.0, -0.012])
TIP_RADIUS = 0.012


class PressButtonDemonstrator(Demonstrator):
    """Modes: ``success``; ``hover`` (stops above the cap, never touches it); ``miss`` (misaligned:
    falls about 4 cm short and presses the housing in front of the cap)."""

    failure_modes = ("hover", "miss")

    def plan(self, frame: Frame) -> list[Waypoint]:
        cap = frame.env_state[:3].astype(np.float64)  # cap body centre
        top = cap[2] + 0.01
        rng = self.rng
        target = cap.copy()
        target[:2] += rng.normal(0.0, 0.002, size=2)
        if self.mode == "miss":  # falls short: the fingertips land on the housing before the cap
            target[0] -= rng.uniform(0.047, 0.052)
        depth = {"success": rng.uniform(0.009, 0.011), "hover": -0.015, "miss": 0.0}[self.mode]
        z_press = top + TIP_RADIUS - depth
        if self.mode == "miss":  # down onto the housing top, 2 cm below the cap's
            z_press = top - 0.02 + TIP_RADIUS - 0.003

        def wrist(tip: np.ndarray) -> np.ndarray:
            return tip - TIP_OFFSET

        q, h = PRESS_QUAT, PRESS_HAND
        above = np.array([target[0], target[1], top + 0.08])
        press = np.array([target[0], target[1], z_press])
        return [
            Waypoint(wrist(above), q, h, speed=0.3, hold=0.3, phase="approach"),
            Waypoint(wrist(press), q, h, speed=0.08, hold=0.4, phase="press"),
            Waypoint(wrist(above), q, h, speed=0.15, hold=0.2, phase="release"),
        ]
