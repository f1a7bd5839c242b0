"""Scripted push: hook the fingertips behind the object and drag it toward the base."""

from __future__ import annotations

import mujoco
import numpy as np

from teleop.demos.base import Demonstrator, Waypoint
from teleop.env import Frame

# Wrist orientation for pushing: palm down, fingers toward +x, pitched 50 deg down and
# curled (hand 0.35) so the fingertips hook behind the object with their pads facing the base.
_PITCH = np.deg2rad(50.0)
_R_HOOK = np.array(
    [[np.cos(_PITCH), 0.0, np.sin(_PITCH)], [0.0, 1.0, 0.0], [-np.sin(_PITCH), 0.0, np.cos(_PITCH)]]
) @ np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
HOOK_QUAT = np.zeros(4)
mujoco.mju_mat2Quat(HOOK_QUAT, _R_HOOK.ravel())
HOOK_HAND = 0.35
# Mean of the index/middle/ring tactile sites relative to the wrist in that pose [m].
TIP_OFFSET = np.array([-0.001, 0.0, -0.062])
TIP_RADIUS = 0.012


class PushDemonstrator(Demonstrator):
    """Modes: ``success``; ``hover`` (passes just above the object, no contact); ``topple``
    (grabs the object's top edge and yanks, so it tips over)."""

    failure_modes = ("hover", "topple")

    def plan(self, frame: Frame) -> list[Waypoint]:
        obj = frame.env_state[:3].astype(np.float64)
        radius, top = 0.035, 2 * float(obj[2])
        rng = self.rng
        back = obj[0] + radius + TIP_RADIUS + 0.02  # fingertips just behind the object
        y = obj[1] + rng.normal(0.0, 0.004)
        z_contact = {"success": 0.032, "hover": top + 0.035, "topple": top - 0.012}[self.mode]
        pull_speed = 0.2 if self.mode == "topple" else rng.uniform(0.06, 0.08)
        pull = rng.uniform(0.11, 0.13)
        lift = 0.05 if self.mode == "topple" else 0.0

        def wrist(tip: np.ndarray) -> np.ndarray:
            return tip - TIP_OFFSET

        q, h = HOOK_QUAT, HOOK_HAND
        return [
            Waypoint(wrist(np.array([back + 0.01, y, top + 0.1])), q, h, speed=0.3, hold=0.3, phase="approach"),
            Waypoint(wrist(np.array([back, y, z_contact])), q, h, speed=0.12, hold=0.15, phase="contact"),
            # toppling: the hook catches the top edge and lifts while it yanks
            Waypoint(
                wrist(np.array([back - pull, y, z_contact + lift])), q, h, speed=pull_speed, hold=0.2, phase="push"
            ),
            Waypoint(wrist(np.array([back - pull, y, z_contact + 0.12])), q, h, speed=0.15, hold=0.3, phase="retreat"),
        ]
