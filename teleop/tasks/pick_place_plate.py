"""Pick and place: put a fruit on a plate."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.config import require
from teleop.tasks.base import Task, TaskConfig, require_placement, sample_apart, up_axis, yaw_quat


@dataclass
class PickPlacePlateConfig(TaskConfig):
    """Pick-and-place settings.

    Attributes:
        fruit_radius: Radius of the (cylindrical) fruit [m].
        fruit_half_height: Half-height of the fruit [m].
        fruit_mass: Mass of the fruit [kg].
        plate_radius: Radius of the plate [m].
        plate_half_height: Half-thickness of the plate's base [m].
        plate_mass: Mass of the plate [kg].
        x_range: Range of the objects' distance in front of the base [m].
        y_range: Lateral range [m].
        min_separation: Smallest initial distance between fruit and plate centres [m].
        margin: The fruit's centre must be this far inside the plate's edge [m].
    """

    fruit_radius: float = 0.026
    fruit_half_height: float = 0.03
    fruit_mass: float = 0.08
    plate_radius: float = 0.09
    plate_half_height: float = 0.005
    plate_mass: float = 0.4
    x_range: tuple[float, float] = (0.46, 0.62)
    y_range: tuple[float, float] = (-0.18, 0.18)
    min_separation: float = 0.16
    margin: float = 0.03

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.fruit_radius > 0 and self.fruit_half_height > 0, "fruit sizes must be > 0 [m]")
        require(self.plate_radius > self.margin + self.fruit_radius, "plate_radius must exceed margin + fruit_radius")
        require(self.fruit_mass > 0 and self.plate_mass > 0, "masses must be > 0 [kg]")
        require_placement(self.x_range, self.y_range, self.min_separation)


class PickPlacePlateTask(Task):
    name = "pick_place_plate"
    description = "Pick up a fruit and place it on a plate, then let go."
    instruction = "Put the peach on the plate."
    object_names = ("fruit", "plate")
    hand_preset = "pinch"

    config: PickPlacePlateConfig

    @classmethod
    def default_config(cls) -> PickPlacePlateConfig:
        return PickPlacePlateConfig()

    def build(self, spec: mujoco.MjSpec) -> None:
        cfg = self.config
        fruit = spec.worldbody.add_body(name="fruit", pos=[0.55, -0.1, cfg.fruit_half_height])
        fruit.add_freejoint(name="fruit_free")
        peach = [0.95, 0.55, 0.3, 1]
        fruit.add_geom(
            name="fruit_geom",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[cfg.fruit_radius, cfg.fruit_half_height, 0],
            mass=cfg.fruit_mass,
            rgba=peach,
            friction=[1.2, 0.01, 0.001],
        )
        fruit.add_geom(  # rounded top, visual only
            type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            size=[cfg.fruit_radius, cfg.fruit_radius, 0.35 * cfg.fruit_radius],
            pos=[0, 0, cfg.fruit_half_height],
            contype=0,
            conaffinity=0,
            mass=0,
            rgba=peach,
        )
        plate = spec.worldbody.add_body(name="plate", pos=[0.55, 0.1, cfg.plate_half_height])
        plate.add_freejoint(name="plate_free")
        white = [0.92, 0.92, 0.9, 1]
        plate.add_geom(
            name="plate_base",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[cfg.plate_radius, cfg.plate_half_height, 0],
            mass=cfg.plate_mass,
            rgba=white,
        )
        n = 24  # the rim: short boxes around the edge, tilted outward
        for k in range(n):
            a = 2 * np.pi * k / n
            quat = np.zeros(4)
            mujoco.mju_euler2Quat(quat, [0.0, -0.6, a], "xyz")
            plate.add_geom(
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.004, cfg.plate_radius * np.pi / n, 0.008],
                pos=[(cfg.plate_radius + 0.003) * np.cos(a), (cfg.plate_radius + 0.003) * np.sin(a), 0.008],
                quat=quat,
                mass=0.005,
                rgba=white,
            )

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        self._fruit, self._plate = self._body_ids

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        cfg = self.config
        xy = sample_apart(rng, cfg.x_range, cfg.y_range, cfg.min_separation)
        self.set_object_pose(data, 0, np.array([*xy[0], cfg.fruit_half_height]), yaw_quat(rng.uniform(-np.pi, np.pi)))
        self.set_object_pose(data, 1, np.array([*xy[1], cfg.plate_half_height]), yaw_quat(rng.uniform(-np.pi, np.pi)))

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        cfg = self.config
        state = self.environment_state(data)
        fruit, plate = state[:3], state[7:10]
        inside = np.linalg.norm(fruit[:2] - plate[:2]) <= cfg.plate_radius - cfg.margin
        on_plate = self._plate in self.touching(model, data, self._fruit)
        upright = up_axis(state[3:7])[2] > 0.9
        return bool(inside and on_plate and upright and not self.hand_touches(model, data, self._fruit))
