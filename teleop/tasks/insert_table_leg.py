"""Table-leg insertion: put a square leg (peg) into its socket."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.config import require
from teleop.tasks.base import Task, TaskConfig, require_placement, sample_apart, up_axis, yaw_quat


@dataclass
class InsertTableLegConfig(TaskConfig):
    """Peg-in-socket settings.

    Attributes:
        leg_half: Half-extents of the leg (square section, standing on end) [m].
        leg_mass: Mass of the leg [kg].
        hole_half: Half-width of the square hole [m] (the clearance is ``hole_half - leg_half[0]``).
        socket_half: Half-width of the socket block [m].
        socket_height: Height of the socket block [m].
        floor: Thickness of the hole's floor [m].
        socket_mass: Mass of the socket block [kg].
        x_range: Range of the objects' distance in front of the base [m].
        y_range: Lateral range [m].
        min_separation: Smallest initial distance between leg and socket centres [m].
        depth: Insertion depth that counts as success, below the socket's top [m].
    """

    leg_half: tuple[float, float, float] = (0.015, 0.015, 0.05)
    leg_mass: float = 0.06
    hole_half: float = 0.02
    socket_half: float = 0.045
    socket_height: float = 0.04
    floor: float = 0.005
    socket_mass: float = 1.0
    x_range: tuple[float, float] = (0.48, 0.62)
    y_range: tuple[float, float] = (-0.16, 0.16)
    min_separation: float = 0.15
    depth: float = 0.02

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.leg_half[0] < self.hole_half < self.socket_half, "need leg_half[0] < hole_half < socket_half")
        require(0 < self.floor < self.socket_height, "need 0 < floor < socket_height [m]")
        require(0 < self.depth <= self.socket_height - self.floor, "depth must be in (0, socket_height - floor] [m]")
        require(self.leg_mass > 0 and self.socket_mass > 0, "masses must be > 0 [kg]")
        require_placement(self.x_range, self.y_range, self.min_separation)


class InsertTableLegTask(Task):
    name = "insert_table_leg"
    description = "Pick up a table leg and insert it at least 2 cm deep into its square socket."
    instruction = "Insert the table leg into the socket."
    object_names = ("leg", "socket")
    hand_preset = "pinch"

    config: InsertTableLegConfig

    @classmethod
    def default_config(cls) -> InsertTableLegConfig:
        return InsertTableLegConfig()

    def build(self, spec: mujoco.MjSpec) -> None:
        cfg = self.config
        leg = spec.worldbody.add_body(name="leg", pos=[0.55, -0.1, cfg.leg_half[2]])
        leg.add_freejoint(name="leg_free")
        leg.add_geom(
            name="leg_geom",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=list(cfg.leg_half),
            mass=cfg.leg_mass,
            rgba=[0.62, 0.42, 0.24, 1],
            friction=[1.2, 0.01, 0.001],
        )
        # The socket: a floor and four walls around a square hole, origin on the table.
        socket = spec.worldbody.add_body(name="socket", pos=[0.55, 0.1, 0.0])
        socket.add_freejoint(name="socket_free")
        grey, s, h, w = [0.35, 0.33, 0.3, 1], cfg.socket_half, cfg.socket_height, cfg.hole_half
        parts = [([s, s, cfg.floor / 2], [0, 0, cfg.floor / 2])]
        wall = (s - w) / 2  # half-thickness of a wall
        for sign in (-1, 1):
            parts.append(([wall, s, h / 2], [sign * (w + wall), 0, h / 2]))
            parts.append(([w, wall, h / 2], [0, sign * (w + wall), h / 2]))
        per = cfg.socket_mass / len(parts)
        for size, pos in parts:
            socket.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos, mass=per, rgba=grey)
        # A 45 deg chamfer around the mouth: thin plates rising outward from the hole's edges.
        c, lip = 0.006, 0.006 * np.sqrt(0.5)  # half slope length, and its horizontal/vertical run
        for sign in (-1, 1):
            for axis in (0, 1):
                pos = [0.0, 0.0, h + lip]
                pos[axis] = sign * (w + lip)
                size = [0.0015, w + 2 * lip, c] if axis == 0 else [w + 2 * lip, 0.0015, c]
                euler = [0.0, sign * np.pi / 4, 0.0] if axis == 0 else [-sign * np.pi / 4, 0.0, 0.0]
                quat = np.zeros(4)
                mujoco.mju_euler2Quat(quat, euler, "xyz")
                socket.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos, quat=quat, mass=0.01, rgba=grey)

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        self._leg, self._socket = self._body_ids

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        cfg = self.config
        xy = sample_apart(rng, cfg.x_range, cfg.y_range, cfg.min_separation)
        self.set_object_pose(data, 0, np.array([*xy[0], cfg.leg_half[2]]), yaw_quat(rng.uniform(-0.3, 0.3)))
        self.set_object_pose(data, 1, np.array([*xy[1], 0.0]), yaw_quat(rng.uniform(-0.3, 0.3)))

    def depth(self, data: mujoco.MjData) -> float:
        """How far the leg's lower end is below the socket's top [m] (negative: above it)."""
        state = self.environment_state(data)
        bottom = state[:3] - up_axis(state[3:7]) * self.config.leg_half[2]
        return float(state[9] + self.config.socket_height - bottom[2])

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        state = self.environment_state(data)
        inside = np.linalg.norm(state[:2] - state[7:9]) <= self.config.hole_half * np.sqrt(2)
        upright = up_axis(state[3:7])[2] > np.cos(np.deg2rad(15))
        deep = self.depth(data) >= self.config.depth
        return bool(inside and upright and deep and not self.hand_touches(model, data, self._leg))
