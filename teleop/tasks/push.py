"""Push: drag a fruit-sized object toward the robot base."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.config import require
from teleop.tasks.base import PlanningEpisode, Task, TaskConfig, up_axis, yaw_quat


@dataclass
class PushConfig(TaskConfig):
    """Push task settings.

    Attributes:
        radius: Object radius [m].
        half_height: Object half-height [m].
        mass: Object mass [kg].
        x_range: Initial distance range in front of the base [m].
        y_range: Initial lateral range [m].
        success_distance: Required decrease of the distance to the base [m].
        upright_deg: Largest tilt still counted as upright [deg].
    """

    radius: float = 0.035
    half_height: float = 0.05
    mass: float = 0.15
    x_range: tuple[float, float] = (0.52, 0.60)
    y_range: tuple[float, float] = (-0.10, 0.10)
    success_distance: float = 0.05
    upright_deg: float = 30.0

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.radius > 0 and self.half_height > 0 and self.mass > 0, "radius, half_height and mass must be > 0")
        require(self.x_range[0] <= self.x_range[1] and self.y_range[0] <= self.y_range[1], "ranges must be (low, high)")


class PushTask(Task):
    name = "push"
    description = "Push a fruit-sized object at least 5 cm toward the robot base without toppling it."
    instruction = "Push the pear toward the robot."
    # reach & push: establish contact behind the fruit, then pull it toward the base
    planning = PlanningEpisode(subgoals=("contact", "push"))
    object_names = ("fruit",)

    config: PushConfig

    @classmethod
    def default_config(cls) -> PushConfig:
        return PushConfig()

    def build(self, spec: mujoco.MjSpec) -> None:
        cfg = self.config
        body = spec.worldbody.add_body(name="fruit", pos=[0.55, 0.0, cfg.half_height])
        body.add_freejoint(name="fruit_free")
        body.add_geom(
            name="fruit_body",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[cfg.radius, cfg.half_height, 0],
            mass=cfg.mass,
            rgba=[0.72, 0.8, 0.25, 1],
            friction=[0.7, 0.005, 0.0001],
        )
        body.add_geom(
            name="fruit_top",
            type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            size=[cfg.radius, cfg.radius, 0.4 * cfg.radius],
            pos=[0, 0, cfg.half_height],
            contype=0,
            conaffinity=0,
            mass=0,
            rgba=[0.72, 0.8, 0.25, 1],
        )
        body.add_geom(
            name="fruit_stem",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[0.004, 0.008, 0],
            pos=[0, 0, cfg.half_height + 0.4 * cfg.radius + 0.006],
            contype=0,
            conaffinity=0,
            mass=0,
            rgba=[0.35, 0.22, 0.1, 1],
        )
        self._start: np.ndarray = np.zeros(3)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        cfg = self.config
        pos = np.array([rng.uniform(*cfg.x_range), rng.uniform(*cfg.y_range), cfg.half_height])
        self.set_object_pose(data, 0, pos, yaw_quat(rng.uniform(-np.pi, np.pi)))
        self._start = pos.copy()

    def distance_gained(self, data: mujoco.MjData) -> float:
        """How much closer to the base (world origin, in the table plane) the object is than at reset [m]."""
        pos = self.environment_state(data)[:3]
        return float(np.linalg.norm(self._start[:2]) - np.linalg.norm(pos[:2]))

    def upright(self, data: mujoco.MjData) -> bool:
        quat = self.environment_state(data)[3:7]
        return bool(up_axis(quat)[2] >= np.cos(np.deg2rad(self.config.upright_deg)))

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return self.distance_gained(data) >= self.config.success_distance and self.upright(data)
