"""Forward kinematics of the robot alone: fingertip sensor frames from recorded joint states."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from teleop import robot as rb


class RobotKinematics:
    """The Panda + Allegro without a scene, for computing frames from ``observation.state`` joints.

    Args:
        menagerie_root: Optional Menagerie-shaped folder; ``None`` loads through mujoco_menagerie.
    """

    def __init__(self, menagerie_root: Path | None = None) -> None:
        self.model = rb.build_robot_spec(menagerie_root, hand_visual="mesh").compile()  # frames only: no hulls
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._arm = np.array([m.jnt_qposadr[m.joint(j).id] for j in rb.ARM_JOINTS])
        self._hand = np.array([m.jnt_qposadr[m.joint(j).id] for j in rb.HAND_JOINTS])
        self._sites = np.array([m.site(t.site).id for t in rb.fingertips()])

    def fingertip_frames(self, arm_q: np.ndarray, hand_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tactile site positions ``(4, 3)`` [m] and rotations ``(4, 3, 3)`` (world frame), finger order."""
        self.data.qpos[self._arm] = arm_q
        self.data.qpos[self._hand] = hand_q
        mujoco.mj_kinematics(self.model, self.data)
        pos = self.data.site_xpos[self._sites].copy()
        rot = self.data.site_xmat[self._sites].reshape(-1, 3, 3).copy()
        return pos, rot
