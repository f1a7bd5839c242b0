"""Rack plate (held-out task): move a plate from its stand into a slot of a dish rack."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.config import require
from teleop.tasks.base import PlanningEpisode, Task, TaskConfig, body_axis, require_placement, sample_apart, yaw_quat


@dataclass
class RackPlateConfig(TaskConfig):
    """Dish-rack settings. The plate's body frame is upright (z up) when the plate stands on edge,
    its faces normal to the body's y axis.

    Attributes:
        plate_radius: Radius of the plate [m].
        plate_thickness: Thickness of the plate [m].
        plate_mass: Mass of the plate [kg].
        slots: Number of slots in the rack.
        slot_width: Gap between two dividers [m].
        divider_thickness: Thickness of a divider [m].
        divider_height: Height of the dividers above the rack's base [m].
        rack_length: Length of the rack along its slots [m].
        base_height: Thickness of the rack's and the stand's base [m].
        rack_mass: Mass of the rack [kg].
        x_range: Range of the objects' distance in front of the base [m].
        y_range: Lateral range [m].
        min_separation: Smallest initial distance between the stand and the rack [m].
        yaw_range: Largest initial yaw of the stand and the rack [rad].
        friction_cone: ``elliptic`` here (see :class:`TaskConfig`): under the pyramidal cones of every
            other task the plate, held by its rim between three fingertips, slid 4 cm in the grip or fell out
            of it while the planner carried it (oracle seeds 10016 and 10018, traced step by step).
    """

    plate_radius: float = 0.07
    plate_thickness: float = 0.02
    plate_mass: float = 0.12
    slots: int = 3
    slot_width: float = 0.036
    divider_thickness: float = 0.004
    divider_height: float = 0.05
    rack_length: float = 0.1
    base_height: float = 0.01
    rack_mass: float = 1.5
    x_range: tuple[float, float] = (0.5, 0.6)
    y_range: tuple[float, float] = (-0.18, 0.18)
    min_separation: float = 0.22
    yaw_range: float = 0.3
    friction_cone: str = "elliptic"

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.slots >= 1, "slots must be >= 1")
        require(self.plate_thickness < self.slot_width, "the plate must fit in a slot (plate_thickness < slot_width)")
        require(self.divider_height < 2 * self.plate_radius, "dividers must be lower than the plate")
        require(self.plate_mass > 0 and self.rack_mass > 0, "masses must be > 0 [kg]")
        require_placement(self.x_range, self.y_range, self.min_separation)

    @property
    def pitch(self) -> float:
        """Distance between neighbouring slot centres [m]."""
        return self.slot_width + self.divider_thickness

    def slot_offsets(self) -> np.ndarray:
        """Slot centres along the rack's y axis, relative to its centre [m]."""
        return (np.arange(self.slots) - (self.slots - 1) / 2) * self.pitch


class RackPlateTask(Task):
    name = "rack_plate"
    description = "Held out: take the plate from its stand and stand it in a slot of the dish rack."
    instruction = "Put the plate in the dish rack."
    # held out: the plate already in grasp; align it over a slot, then insert it and let go
    planning = PlanningEpisode(start="carry", subgoals=("align", "retreat"))
    object_names = ("plate", "rack", "stand")
    hand_preset = "pinch"

    config: RackPlateConfig

    @classmethod
    def default_config(cls) -> RackPlateConfig:
        return RackPlateConfig()

    def build(self, spec: mujoco.MjSpec) -> None:
        cfg = self.config
        box = mujoco.mjtGeom.mjGEOM_BOX
        plate = spec.worldbody.add_body(name="plate", pos=[0.55, -0.1, 0.1])
        plate.add_freejoint(name="plate_free")
        edge_on = [np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0]  # the cylinder's axis along the body's y
        plate.add_geom(
            name="plate_geom",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[cfg.plate_radius, cfg.plate_thickness / 2, 0],
            quat=edge_on,
            mass=cfg.plate_mass,
            rgba=[0.93, 0.93, 0.97, 1],
            friction=[1.2, 0.01, 0.001],
        )
        plate.add_geom(  # a painted band on each face, visual only
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[0.7 * cfg.plate_radius, cfg.plate_thickness / 2 + 0.0005, 0],
            quat=edge_on,
            contype=0,
            conaffinity=0,
            mass=0,
            rgba=[0.3, 0.45, 0.75, 1],
        )
        wood = [0.6, 0.45, 0.3, 1]
        n, half_len, hb = cfg.slots, cfg.rack_length / 2, cfg.base_height / 2
        rack = spec.worldbody.add_body(name="rack", pos=[0.55, 0.1, 0.0])
        rack.add_freejoint(name="rack_free")
        half_width = n * cfg.pitch / 2 + cfg.divider_thickness / 2
        parts = [([half_len, half_width, hb], [0, 0, hb])]
        for y in (np.arange(n + 1) - n / 2) * cfg.pitch:
            parts.append(
                ([half_len, cfg.divider_thickness / 2, cfg.divider_height / 2], [0, y, 2 * hb + cfg.divider_height / 2])
            )
        for sign in (-1, 1):  # low bars across both ends keep a plate from rolling out along its slot
            parts.append(([0.004, half_width, 0.008], [sign * (half_len - 0.004), 0, 2 * hb + 0.008]))
        for size, pos in parts:
            rack.add_geom(type=box, size=size, pos=pos, mass=cfg.rack_mass / len(parts), rgba=wood)
        # The stand the plate starts in: one slot with low walls.
        stand = spec.worldbody.add_body(name="stand", pos=[0.55, -0.1, 0.0])
        stand.add_freejoint(name="stand_free")
        grey = [0.4, 0.4, 0.45, 1]
        stand.add_geom(type=box, size=[0.04, 0.035, hb], pos=[0, 0, hb], mass=0.6, rgba=grey)
        for sign in (-1, 1):
            y = sign * (cfg.slot_width / 2 + cfg.divider_thickness / 2)
            stand.add_geom(
                type=box, size=[0.03, cfg.divider_thickness / 2, 0.02], pos=[0, y, 2 * hb + 0.02], mass=0.1, rgba=grey
            )

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        self._plate, self._rack, self._stand = self._body_ids

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        cfg = self.config
        xy = sample_apart(rng, cfg.x_range, cfg.y_range, cfg.min_separation)
        stand, rack = xy
        stand_yaw, rack_yaw = rng.uniform(-cfg.yaw_range, cfg.yaw_range, size=2)
        self.set_object_pose(data, 2, np.array([*stand, 0.0]), yaw_quat(stand_yaw))
        self.set_object_pose(data, 1, np.array([*rack, 0.0]), yaw_quat(rack_yaw))
        centre = np.array([*stand, cfg.base_height + cfg.plate_radius])
        self.set_object_pose(data, 0, centre, yaw_quat(stand_yaw))

    def plate_bottom(self, state: np.ndarray) -> np.ndarray:
        """The lowest point of the plate's mid-plane rim, where it rests (world frame) [m], from the
        :meth:`environment_state` ``state``: straight below its centre when it stands upright,
        ``plate_radius * sin(lean)`` beside it when it leans; its centre when it lies flat."""
        normal = body_axis(state[3:7], 1)
        down = np.array([0.0, 0.0, -1.0]) - normal * -normal[2]  # straight down, within the plate's plane
        length = float(np.linalg.norm(down))
        return state[:3] + (self.config.plate_radius * down / length if length > 1e-6 else 0.0)

    def slot_of(self, data: mujoco.MjData) -> int | None:
        """Index of the slot the plate stands in, or None: the slot whose dividers its bottom
        (:meth:`plate_bottom`, in the rack's frame) is between. Not its centre: a plate leaning on a
        divider (``success`` allows 20 degrees; one let fall against a divider settles at about 16) has its
        centre up to 2 cm beside the 1 cm of play a slot leaves."""
        cfg = self.config
        state = self.environment_state(data)
        rot = data.xmat[self._rack].reshape(3, 3)
        local = rot.T @ (self.plate_bottom(state) - state[7:10])
        if abs(local[0]) > cfg.rack_length / 2:
            return None
        free = (cfg.slot_width - cfg.plate_thickness) / 2 + 0.002
        for k, y in enumerate(cfg.slot_offsets()):
            if abs(local[1] - y) <= free:
                return k
        return None

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        cfg = self.config
        state = self.environment_state(data)
        standing = state[2] - state[9] - cfg.base_height - cfg.plate_radius < 0.01  # resting on the base
        upright = abs(body_axis(state[3:7], 1)[2]) < np.sin(np.deg2rad(20))  # faces vertical (it may roll)
        in_slot = self.slot_of(data) is not None
        return bool(in_slot and standing and upright and not self.hand_touches(model, data, self._plate))
