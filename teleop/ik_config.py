"""Settings of the wrist IK (a plain dataclass; the solver lives in :mod:`teleop.ik`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop.config import require


@dataclass
class IKConfig:
    """Settings of the wrist IK.

    Attributes:
        workspace_low: Lower corner of the box the wrist target is clamped to, world frame [m].
        workspace_high: Upper corner of that box [m].
        max_joint_velocity: Joint speed limit used by the IK [rad/s].
        iterations: IK sub-iterations per control period.
        posture_cost: Weight of the posture task relative to the wrist frame task.
        damping: Levenberg-Marquardt damping of the QP.
    """

    workspace_low: tuple[float, float, float] = (0.2, -0.45, 0.01)
    workspace_high: tuple[float, float, float] = (0.85, 0.45, 0.75)
    max_joint_velocity: float = 2.0
    iterations: int = 4
    posture_cost: float = 1e-2
    damping: float = 1e-4
    solver: str = "daqp"

    def __post_init__(self) -> None:
        low, high = np.asarray(self.workspace_low), np.asarray(self.workspace_high)
        require(low.shape == (3,) and high.shape == (3,), "workspace_low/high must each hold 3 numbers [m]")
        require(bool(np.all(low < high)), f"workspace_low {low} must be below workspace_high {high}")
        require(self.max_joint_velocity > 0, "max_joint_velocity must be > 0 [rad/s]")
        require(self.iterations >= 1, "iterations must be >= 1")
