"""Lampshade insertion: lower a shade (a ring with a spider and finial) over a lamp's post."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.config import require
from teleop.tasks.base import Task, TaskConfig, require_placement, sample_apart, up_axis, yaw_quat


@dataclass
class InsertLampshadeConfig(TaskConfig):
    """Lampshade settings (the shade's origin is the centre of its ring's lower edge).

    Attributes:
        ring_radius: Radius of the shade's ring [m].
        ring_height: Height of the ring [m].
        finial_radius: Radius of the finial knob on top, where the shade is held [m].
        finial_height: Height of the finial knob above the spider [m].
        shade_mass: Mass of the shade [kg].
        post_radius: Radius of the lamp's post [m].
        post_height: Height of the post above the lamp's base [m].
        base_radius: Radius of the lamp's base disk [m].
        base_height: Thickness of the base disk [m].
        lamp_mass: Mass of the lamp [kg].
        x_range: Range of the objects' distance in front of the base [m].
        y_range: Lateral range [m].
        min_separation: Smallest initial distance between shade and lamp [m].
        below: The ring's lower edge must end this far below the post's top [m].
    """

    ring_radius: float = 0.045
    ring_height: float = 0.07
    finial_radius: float = 0.021
    finial_height: float = 0.035
    shade_mass: float = 0.08
    post_radius: float = 0.015
    post_height: float = 0.06
    base_radius: float = 0.065
    base_height: float = 0.01
    lamp_mass: float = 1.5
    x_range: tuple[float, float] = (0.48, 0.62)
    y_range: tuple[float, float] = (-0.18, 0.18)
    min_separation: float = 0.2
    below: float = 0.03

    def __post_init__(self) -> None:
        super().__post_init__()
        require(
            self.post_radius + 0.005 < self.ring_radius < self.base_radius,
            "need post_radius < ring_radius < base_radius",
        )
        require(
            self.post_height < self.ring_height, "the post must be shorter than the ring (the spider rests above it)"
        )
        require(0 < self.below < self.post_height, "below must be in (0, post_height) [m]")
        require(self.shade_mass > 0 and self.lamp_mass > 0, "masses must be > 0 [kg]")
        require_placement(self.x_range, self.y_range, self.min_separation)


class InsertLampshadeTask(Task):
    name = "insert_lampshade"
    description = "Pick up a lampshade by its finial and lower its ring over the lamp's post."
    instruction = "Put the lampshade on the lamp."
    object_names = ("shade", "lamp")
    hand_preset = "pinch"

    config: InsertLampshadeConfig

    @classmethod
    def default_config(cls) -> InsertLampshadeConfig:
        return InsertLampshadeConfig()

    def build(self, spec: mujoco.MjSpec) -> None:
        cfg = self.config
        box, cyl = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER
        shade = spec.worldbody.add_body(name="shade", pos=[0.55, -0.1, 0.0])
        shade.add_freejoint(name="shade_free")
        cloth, brass = [0.93, 0.87, 0.7, 1], [0.75, 0.6, 0.25, 1]
        n, r, h = 16, cfg.ring_radius, cfg.ring_height
        parts = 0.8 * cfg.shade_mass / n
        for k in range(n):  # the ring: panels around the rim
            a = 2 * np.pi * k / n
            shade.add_geom(
                type=box,
                size=[0.002, r * np.tan(np.pi / n), h / 2],
                pos=[r * np.cos(a), r * np.sin(a), h / 2],
                quat=[np.cos(a / 2), 0, 0, np.sin(a / 2)],
                mass=parts,
                rgba=cloth,
            )
        for k in range(3):  # the spider: three spokes from the rim to the centre
            a = 2 * np.pi * k / 3
            shade.add_geom(
                type=box,
                size=[r / 2, 0.002, 0.002],
                pos=[r / 2 * np.cos(a), r / 2 * np.sin(a), h],
                quat=[np.cos(a / 2), 0, 0, np.sin(a / 2)],
                mass=0.02 * cfg.shade_mass,
                rgba=brass,
            )
        shade.add_geom(
            name="finial",
            type=cyl,
            size=[cfg.finial_radius, cfg.finial_height / 2, 0],
            pos=[0, 0, h + cfg.finial_height / 2],
            mass=0.14 * cfg.shade_mass,
            rgba=brass,
            friction=[1.2, 0.01, 0.001],
        )
        lamp = spec.worldbody.add_body(name="lamp", pos=[0.55, 0.1, 0.0])
        lamp.add_freejoint(name="lamp_free")
        dark = [0.2, 0.2, 0.22, 1]
        lamp.add_geom(
            type=cyl,
            size=[cfg.base_radius, cfg.base_height / 2, 0],
            pos=[0, 0, cfg.base_height / 2],
            mass=0.8 * cfg.lamp_mass,
            rgba=dark,
        )
        lamp.add_geom(
            type=cyl,
            size=[cfg.post_radius, cfg.post_height / 2, 0],
            pos=[0, 0, cfg.base_height + cfg.post_height / 2],
            mass=0.2 * cfg.lamp_mass,
            rgba=dark,
        )

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        self._shade, self._lamp = self._body_ids

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        cfg = self.config
        xy = sample_apart(rng, cfg.x_range, cfg.y_range, cfg.min_separation)
        for k in range(2):
            self.set_object_pose(data, k, np.array([*xy[k], 0.0]), yaw_quat(rng.uniform(-np.pi, np.pi)))

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        cfg = self.config
        state = self.environment_state(data)
        shade, lamp = state[:3], state[7:10]
        around = np.linalg.norm(shade[:2] - lamp[:2]) < cfg.ring_radius - cfg.post_radius
        low = shade[2] <= lamp[2] + cfg.base_height + cfg.post_height - cfg.below
        upright = up_axis(state[3:7])[2] > np.cos(np.deg2rad(20))
        return bool(around and low and upright and not self.hand_touches(model, data, self._shade))
