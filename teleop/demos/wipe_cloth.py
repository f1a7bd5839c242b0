"""Scripted wipe: fingertip pads pressed onto the cloth, dragged sideways."""

from __future__ import annotations

import numpy as np

from teleop.demos.base import Demonstrator, Waypoint
from teleop.demos.press_button import PRESS_HAND, PRESS_QUAT, TIP_OFFSET, TIP_RADIUS
from teleop.env import Frame


class WipeClothDemonstrator(Demonstrator):
    """Modes: ``success``; ``hover`` (wipes just above the cloth, no contact); ``lift`` (loses contact
    early in the stroke, so the cloth moves only a few centimetres)."""

    failure_modes = ("hover", "lift")

    def plan(self, frame: Frame) -> list[Waypoint]:
        cloth = frame.env_state[:3].astype(np.float64)
        rng = self.rng
        top = 2 * float(cloth[2])
        z_touch = top + TIP_RADIUS - rng.uniform(0.004, 0.006)  # press a few mm in
        if self.mode == "hover":
            z_touch = top + TIP_RADIUS + 0.015
        stroke = rng.uniform(0.13, 0.15)
        start = np.array([cloth[0] + rng.normal(0.0, 0.004), cloth[1], z_touch])
        end = start + np.array([0.0, stroke, 0.0])
        q, h = PRESS_QUAT, PRESS_HAND

        def wrist(tip: np.ndarray) -> np.ndarray:
            return tip - TIP_OFFSET

        up, lift = np.array([0.0, 0.0, 0.08]), np.array([0.0, 0.0, 0.03])
        if self.mode == "lift":
            lifted = start + np.array([0.0, 0.04, 0.0]) + lift
            wipe = [
                Waypoint(wrist(lifted), q, h, speed=0.08, phase="wipe"),
                Waypoint(wrist(end + lift), q, h, speed=0.08, phase="wipe"),
            ]
        else:
            wipe = [Waypoint(wrist(end), q, h, speed=rng.uniform(0.07, 0.09), hold=0.2, phase="wipe")]
        return [
            Waypoint(wrist(start + up), q, h, speed=0.3, hold=0.2, phase="approach"),
            Waypoint(wrist(start), q, h, speed=0.08, hold=0.3, phase="contact"),
            *wipe,
            Waypoint(wrist(end + up), q, h, speed=0.15, hold=0.2, phase="retreat"),
        ]
