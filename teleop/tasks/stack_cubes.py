"""Stack cubes: pick the blue cube and stack it on the yellow one."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.config import require
from teleop.tasks.base import PlanningEpisode, Task, TaskConfig, body_axis, require_placement, sample_apart, yaw_quat


def flat(quat: np.ndarray) -> bool:
    """Whether a cube rests on one of its faces, whichever: one of its axes within ~18 degrees of vertical
    (a cube that fell onto a side and was stacked so is stacked, one leaning on an edge is not)."""
    return max(abs(float(body_axis(quat, k)[2])) for k in range(3)) > 0.95


@dataclass
class StackCubesConfig(TaskConfig):
    """Cube-stacking settings.

    Attributes:
        blue_half: Half-size of the blue (grasped) cube [m].
        yellow_half: Half-size of the yellow (base) cube [m].
        blue_mass: Mass of the blue cube [kg].
        yellow_mass: Mass of the yellow cube [kg].
        x_range: Range of the cubes' distance in front of the base [m].
        y_range: Lateral range of the cubes [m].
        min_separation: Smallest initial distance between the cubes' centres [m].
        yaw_range: Largest initial yaw of either cube [rad].
        tolerance: Largest horizontal offset of blue from yellow's centre that counts as stacked (its
            centre of mass over the top face) [m].
    """

    blue_half: float = 0.025
    yellow_half: float = 0.03
    blue_mass: float = 0.05
    yellow_mass: float = 0.3
    x_range: tuple[float, float] = (0.48, 0.62)
    y_range: tuple[float, float] = (-0.15, 0.15)
    min_separation: float = 0.12
    yaw_range: float = 0.3
    tolerance: float = 0.03

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.blue_half > 0 and self.yellow_half > 0, "cube half-sizes must be > 0 [m]")
        require(self.blue_mass > 0 and self.yellow_mass > 0, "cube masses must be > 0 [kg]")
        require_placement(self.x_range, self.y_range, self.min_separation)


class StackCubesTask(Task):
    name = "stack_cubes"
    description = "Pick the blue cube and stack it on the yellow cube, then let go."
    instruction = "Stack the blue cube on the yellow cube."
    planning = PlanningEpisode(subgoals=("lift", "retreat"))  # grasp and lift, then place and let go
    object_names = ("blue_cube", "yellow_cube")
    hand_preset = "pinch"

    config: StackCubesConfig

    @classmethod
    def default_config(cls) -> StackCubesConfig:
        return StackCubesConfig()

    def build(self, spec: mujoco.MjSpec) -> None:
        cfg = self.config
        for name, half, mass, rgba, y in (
            ("blue_cube", cfg.blue_half, cfg.blue_mass, [0.15, 0.3, 0.85, 1], -0.1),
            ("yellow_cube", cfg.yellow_half, cfg.yellow_mass, [0.95, 0.8, 0.1, 1], 0.1),
        ):
            body = spec.worldbody.add_body(name=name, pos=[0.55, y, half])
            body.add_freejoint(name=f"{name}_free")
            body.add_geom(
                name=f"{name}_geom",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[half] * 3,
                mass=mass,
                rgba=rgba,
                friction=[1.2, 0.01, 0.001],
            )

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        self._blue, self._yellow = self._body_ids

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        cfg = self.config
        xy = sample_apart(rng, cfg.x_range, cfg.y_range, cfg.min_separation)
        for k, half in enumerate((cfg.blue_half, cfg.yellow_half)):
            yaw = rng.uniform(-cfg.yaw_range, cfg.yaw_range)
            self.set_object_pose(data, k, np.array([*xy[k], half]), yaw_quat(yaw))

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        cfg = self.config
        state = self.environment_state(data)
        blue, yellow = state[:3], state[7:10]
        on_top = abs(blue[2] - (yellow[2] + cfg.yellow_half + cfg.blue_half)) < 0.005
        centred = np.linalg.norm(blue[:2] - yellow[:2]) <= cfg.tolerance
        upright = flat(state[3:7]) and flat(state[10:14])
        return bool(on_top and centred and upright and not self.hand_touches(model, data, self._blue))
