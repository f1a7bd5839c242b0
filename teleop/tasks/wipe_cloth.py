"""Wipe cloth: press the fingertips onto a cloth and wipe it sideways across the table."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.config import require
from teleop.tasks.base import PlanningEpisode, Task, TaskConfig, yaw_quat


@dataclass
class WipeClothConfig(TaskConfig):
    """Wipe-cloth task settings.

    The cloth is a thin sliding body: it slides on the table with low friction (an explicit contact
    pair) and grips the fingers with the hand's higher friction, so it follows a hand pressed onto it.

    Attributes:
        half_size: Half-extents of the cloth (x, y, thickness/2) [m].
        mass: Cloth mass [kg].
        table_friction: Sliding friction between cloth and table.
        x_range: Initial distance range in front of the base [m].
        y_range: Initial lateral range [m].
        success_distance: Required displacement to the left (+y, as instructed and demonstrated) [m].
        rest_tolerance: How far the cloth's centre may be from resting on the table top and still count
            (a cloth pushed off the table or flung is not wiped) [m].
    """

    half_size: tuple[float, float, float] = (0.07, 0.07, 0.0015)
    mass: float = 0.05
    table_friction: float = 0.25
    x_range: tuple[float, float] = (0.50, 0.58)
    y_range: tuple[float, float] = (-0.14, -0.06)
    success_distance: float = 0.08
    rest_tolerance: float = 0.01

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.mass > 0 and min(self.half_size) > 0, "mass and half_size must be > 0")
        require(0 < self.table_friction < 1, "table_friction must be in (0, 1)")
        require(self.rest_tolerance > 0, "rest_tolerance must be > 0")


class WipeClothTask(Task):
    name = "wipe_cloth"
    description = "Press the fingertips onto a cloth and wipe it at least 8 cm to the left, on the table."
    instruction = "Wipe the cloth to the left."
    planning = PlanningEpisode(subgoals=("contact", "wipe"))  # touch the cloth, then wipe it
    object_names = ("cloth",)

    config: WipeClothConfig

    @classmethod
    def default_config(cls) -> WipeClothConfig:
        return WipeClothConfig()

    def build(self, spec: mujoco.MjSpec) -> None:
        cfg = self.config
        body = spec.worldbody.add_body(name="cloth", pos=[0.55, -0.1, cfg.half_size[2]])
        body.add_freejoint(name="cloth_free")
        body.add_geom(
            name="cloth_geom",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(cfg.half_size),
            mass=cfg.mass,
            rgba=[0.2, 0.45, 0.85, 1],
            friction=[1.0, 0.005, 0.0001],
        )
        # Low sliding friction against the table: an explicit pair replaces the default contact.
        spec.add_exclude(bodyname1="cloth", bodyname2="world")
        spec.add_pair(
            geomname1="cloth_geom",
            geomname2="table",
            condim=3,
            friction=[cfg.table_friction, cfg.table_friction, 0.005, 0.0001, 0.0001],
        )
        # and the floor, so a cloth pushed off the table lands there rather than falling forever
        spec.add_pair(geomname1="cloth_geom", geomname2="floor", condim=3)
        self._start: np.ndarray = np.zeros(3)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        cfg = self.config
        pos = np.array([rng.uniform(*cfg.x_range), rng.uniform(*cfg.y_range), cfg.half_size[2]])
        self.set_object_pose(data, 0, pos, yaw_quat(rng.uniform(-0.3, 0.3)))
        self._start = pos.copy()

    def sideways(self, data: mujoco.MjData) -> float:
        """Displacement of the cloth along +y since reset [m]."""
        return float(self.environment_state(data)[1] - self._start[1])

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        """Wiped at least ``success_distance`` to the left, the cloth still lying on the table (before,
        any sideways displacement counted: planners that pushed the cloth off the table, or right,
        scored as successes)."""
        cfg = self.config
        resting = abs(self.environment_state(data)[2] - cfg.half_size[2]) <= cfg.rest_tolerance
        return resting and self.sideways(data) >= cfg.success_distance
