"""Wrist controller: 8-D actions -> a wrist pose target -> arm joint targets through mink IK."""

from __future__ import annotations

import logging

import mink
import mujoco
import numpy as np

from teleop.ik_config import IKConfig
from teleop.names import ARM_JOINTS, PALM_SITE

__all__ = ["IKConfig", "WristController", "quat_multiply"]

logger = logging.getLogger(__name__)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of two wxyz quaternions."""
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    return out


class WristController:
    """Keeps a wrist (palm site) target and solves arm joint targets for it with mink.

    The IK runs on an arm-only model whose palm site is welded where the hand puts it, so hand
    joints and free objects never enter the optimisation.

    Args:
        ik_model: Arm-only model from :func:`teleop.robot.build_ik_spec`.
        config: IK settings.
    """

    def __init__(self, ik_model: mujoco.MjModel, config: IKConfig) -> None:
        self.config = config
        self.model = ik_model
        self.configuration = mink.Configuration(ik_model)
        self.frame_task = mink.FrameTask(PALM_SITE, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1.0)
        self.posture_task = mink.PostureTask(ik_model, cost=config.posture_cost)
        self.limits = [
            mink.ConfigurationLimit(ik_model),
            mink.VelocityLimit(ik_model, {name: config.max_joint_velocity for name in ARM_JOINTS}),
        ]
        self._low = np.asarray(config.workspace_low, dtype=np.float64)
        self._high = np.asarray(config.workspace_high, dtype=np.float64)
        self.target_pos: np.ndarray = np.zeros(3)
        self.target_quat: np.ndarray = np.array([1.0, 0.0, 0.0, 0.0])
        self.clamped = False

    def reset(self, q_arm: np.ndarray, posture: np.ndarray | None = None) -> None:
        """Sync to measured arm joints [rad]; the target becomes the current wrist pose."""
        self.configuration.update(np.asarray(q_arm, dtype=np.float64))
        self.posture_task.set_target(np.asarray(q_arm if posture is None else posture, dtype=np.float64))
        pose = self.wrist_pose()
        self.target_pos = pose.translation().copy()
        self.target_quat = pose.rotation().wxyz.copy()
        self.clamped = False

    def wrist_pose(self) -> mink.SE3:
        """The wrist pose of the IK's current joint solution."""
        return self.configuration.get_transform_frame_to_world(PALM_SITE, "site")

    def set_target(self, pos: np.ndarray, quat: np.ndarray) -> None:
        """Set an absolute wrist target (position [m], wxyz quaternion), clamped to the workspace."""
        pos = np.asarray(pos, dtype=np.float64)
        clipped = np.clip(pos, self._low, self._high)
        outside = bool(np.any(np.abs(clipped - pos) > 1e-9))
        if outside and not self.clamped:
            logger.warning(
                "Wrist target %s is outside the workspace [%s, %s]; clamped to %s",
                np.round(pos, 3),
                self._low,
                self._high,
                np.round(clipped, 3),
            )
        self.clamped = outside
        self.target_pos = clipped
        quat = np.asarray(quat, dtype=np.float64)
        self.target_quat = quat / np.linalg.norm(quat)

    def apply_delta(self, dpos: np.ndarray, dquat: np.ndarray) -> None:
        """Move the target by a world-frame translation [m] and a world-frame rotation (wxyz)."""
        self.set_target(self.target_pos + dpos, quat_multiply(dquat, self.target_quat))

    def solve(self, dt: float) -> np.ndarray:
        """Advance the IK toward the target over one control period ``dt`` [s]; return arm joints [rad]."""
        target = mink.SE3.from_rotation_and_translation(mink.SO3(self.target_quat), self.target_pos)
        self.frame_task.set_target(target)
        tasks = [self.frame_task, self.posture_task]
        sub_dt = dt / self.config.iterations
        for _ in range(self.config.iterations):
            vel = mink.solve_ik(
                self.configuration, tasks, sub_dt, self.config.solver, damping=self.config.damping, limits=self.limits
            )
            self.configuration.integrate_inplace(vel, sub_dt)
        return self.configuration.q.copy()

    def position_error(self) -> float:
        """Distance between the IK solution's wrist and the target [m]."""
        return float(np.linalg.norm(self.wrist_pose().translation() - self.target_pos))
