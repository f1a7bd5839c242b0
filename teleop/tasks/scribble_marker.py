"""Scribble: take a marker from its cup and draw on a sheet of paper; the ink stays on the sheet.

Ink is not physics: the task keeps the segments in the paper's frame and draws them into the rendered
scene (``decorate_scene``), so it costs neither collision checks nor tactile rays.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.config import require
from teleop.tasks.base import Task, TaskConfig, require_placement, sample_apart, yaw_quat


@dataclass
class ScribbleMarkerConfig(TaskConfig):
    """Scribble settings.

    Attributes:
        marker_half_width: Half-width of the chunky marker's square body [m].
        marker_half_length: Half-length of the marker's body [m].
        nib_radius: Radius of the felt nib at its lower end [m].
        nib_length: How far the nib sticks out of the body [m].
        marker_mass: Mass of the marker [kg].
        cup_radius: Inner radius of the cup the marker stands in [m].
        cup_height: Height of the cup [m].
        paper_half: Half-extents of the paper in the table plane [m].
        ink_width: Width of the ink line [m].
        ink_spacing: Ink is laid down each time the nib has moved this far on the paper [m].
        ink_gap: The nib marks the paper when it is at most this far from it [m].
        max_ink: Most ink segments in one episode.
        x_range: Range of the objects' distance in front of the base [m].
        y_range: Lateral range [m].
        min_separation: Smallest initial distance between the cup and the paper's centre [m].
        success_length: Ink trace length that counts as success [m].
    """

    marker_half_width: float = 0.014
    marker_half_length: float = 0.06
    nib_radius: float = 0.005
    nib_length: float = 0.01
    marker_mass: float = 0.05
    cup_radius: float = 0.0215
    cup_height: float = 0.05
    paper_half: tuple[float, float] = (0.105, 0.0745)
    ink_width: float = 0.006
    ink_spacing: float = 0.003
    ink_gap: float = 0.0015
    max_ink: int = 2000
    x_range: tuple[float, float] = (0.48, 0.60)
    y_range: tuple[float, float] = (-0.15, 0.15)
    min_separation: float = 0.2
    success_length: float = 0.10

    def __post_init__(self) -> None:
        super().__post_init__()
        require(
            self.marker_half_width * np.sqrt(2) < self.cup_radius,
            "the marker must fit in its cup (its half-diagonal < cup_radius)",
        )
        require(self.cup_height < 2 * self.marker_half_length, "the marker must stick out of its cup")
        require(self.ink_spacing > 0 and self.ink_width > 0, "ink_spacing and ink_width must be > 0 [m]")
        require(self.max_ink >= 1, "max_ink must be >= 1")
        require(self.success_length > 0, "success_length must be > 0 [m]")
        require_placement(self.x_range, self.y_range, self.min_separation)


class ScribbleMarkerTask(Task):
    name = "scribble_marker"
    description = "Take the marker out of its cup and scribble a trace of at least 10 cm on the paper."
    instruction = "Scribble on the paper with the marker."
    object_names = ("marker", "paper", "cup")
    hand_preset = "pinch"

    config: ScribbleMarkerConfig

    @classmethod
    def default_config(cls) -> ScribbleMarkerConfig:
        return ScribbleMarkerConfig()

    def build(self, spec: mujoco.MjSpec) -> None:
        cfg = self.config
        box, cyl = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER
        # The marker stands nib down; its origin is the body's centre.
        marker = spec.worldbody.add_body(name="marker", pos=[0.5, -0.1, 0.1])
        marker.add_freejoint(name="marker_free")
        marker.add_geom(
            type=box,
            size=[cfg.marker_half_width, cfg.marker_half_width, cfg.marker_half_length],
            mass=cfg.marker_mass,
            rgba=[0.1, 0.1, 0.12, 1],
            friction=[1.2, 0.01, 0.001],
        )
        marker.add_geom(  # a coloured band, so the marker's colour shows from afar
            type=box,
            size=[cfg.marker_half_width + 0.0005, cfg.marker_half_width + 0.0005, 0.012],
            pos=[0, 0, cfg.marker_half_length - 0.012],
            contype=0,
            conaffinity=0,
            mass=0,
            rgba=[0.1, 0.3, 0.9, 1],
        )
        marker.add_geom(
            name="nib",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[cfg.nib_radius, cfg.nib_length / 2, 0],
            pos=[0, 0, -cfg.marker_half_length - cfg.nib_length / 2 + cfg.nib_radius],
            mass=0.002,
            rgba=[0.1, 0.3, 0.9, 1],
            friction=[0.15, 0.005, 0.0001],  # felt glides on paper
        )
        paper = spec.worldbody.add_body(name="paper", pos=[0.55, 0.1, 0.0005])
        paper.add_freejoint(name="paper_free")
        paper.add_geom(
            name="paper_sheet",
            type=box,
            size=[*cfg.paper_half, 0.0005],
            mass=0.3,  # a pad of paper: heavy enough not to slide under the nib
            rgba=[0.97, 0.97, 0.95, 1],
            # MuJoCo takes the larger friction of two geoms: low here so the nib glides on the
            # paper, while the table's friction holds the paper in place
            friction=[0.15, 0.005, 0.0001],
        )
        cup = spec.worldbody.add_body(name="cup", pos=[0.5, -0.1, 0.0])
        cup.add_freejoint(name="cup_free")
        n, r, h = 12, cfg.cup_radius, cfg.cup_height
        grey = [0.55, 0.55, 0.6, 1]
        cup.add_geom(type=cyl, size=[r + 0.004, 0.003, 0], pos=[0, 0, 0.003], mass=0.3, rgba=grey)
        for k in range(n):
            a = 2 * np.pi * k / n
            cup.add_geom(
                type=box,
                size=[0.002, (r + 0.002) * np.tan(np.pi / n), h / 2],
                pos=[(r + 0.002) * np.cos(a), (r + 0.002) * np.sin(a), h / 2],
                quat=[np.cos(a / 2), 0, 0, np.sin(a / 2)],
                mass=0.02,
                rgba=grey,
            )

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        self._marker, self._paper, self._cup = self._body_ids
        self._nib = model.geom("nib").id
        self._sheet = model.geom("paper_sheet").id
        self._reset_ink()

    def _reset_ink(self) -> None:
        self.ink = np.zeros((0, 2, 3))  # segments (start, end) in the paper's frame [m]
        self._last: np.ndarray | None = None  # last inked point, paper frame; None between strokes
        self.trace_length = 0.0

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        cfg = self.config
        xy = sample_apart(rng, cfg.x_range, cfg.y_range, cfg.min_separation)
        cup, paper = xy
        self.set_object_pose(data, 2, np.array([*cup, 0.0]), yaw_quat(rng.uniform(-np.pi, np.pi)))
        floor = 0.006 + cfg.nib_length + cfg.marker_half_length
        self.set_object_pose(data, 0, np.array([*cup, floor]), yaw_quat(rng.uniform(-np.pi, np.pi)))
        self.set_object_pose(data, 1, np.array([*paper, 0.0005]), yaw_quat(rng.uniform(-0.4, 0.4)))
        self._reset_ink()

    def _nib_on_paper(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray | None:
        """Where the nib marks the sheet (world frame) [m], or None: the felt wets the paper when it
        is within ``ink_gap`` of it (so contact chatter does not break a stroke)."""
        fromto = np.zeros(6)
        dist = mujoco.mj_geomDistance(model, data, self._nib, self._sheet, 0.01, fromto)
        return fromto[3:].copy() if dist <= self.config.ink_gap else None

    def after_step(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Lay ink where the nib marks the paper: a segment from the last inked point to this one."""
        touch = self._nib_on_paper(model, data)
        if touch is None:
            self._last = None
            return
        rot = data.xmat[self._paper].reshape(3, 3)
        local = rot.T @ (touch - data.xpos[self._paper])
        local[2] = 0.0006  # on the sheet's surface
        if self._last is None:
            self._last = local
            return
        length = float(np.linalg.norm(local - self._last))
        if length < self.config.ink_spacing or len(self.ink) >= self.config.max_ink:
            return
        self.ink = np.concatenate([self.ink, np.stack([self._last, local])[None]])
        self.trace_length += length
        self._last = local

    def decorate_scene(self, scene: mujoco.MjvScene, data: mujoco.MjData) -> None:
        """Draw the ink on the paper, where the paper is now: one capsule per segment (visual only)."""
        rot = data.xmat[self._paper].reshape(3, 3)
        pos = data.xpos[self._paper]
        rgba = np.array([0.05, 0.1, 0.55, 1.0], dtype=np.float32)
        for a, b in self.ink:
            if scene.ngeom >= scene.maxgeom:
                break
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.zeros(9), rgba)
            mujoco.mjv_connector(
                geom, mujoco.mjtGeom.mjGEOM_CAPSULE, self.config.ink_width / 2, pos + rot @ a, pos + rot @ b
            )
            scene.ngeom += 1

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return self.trace_length >= self.config.success_length
