"""Simulation settings of :class:`teleop.env.SimEnv` (a plain dataclass, importable without MuJoCo)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from teleop.config import require
from teleop.ik_config import IKConfig
from teleop.tactile.config import TactileConfig

VISUALS = ("hull", "mesh")  # how the camera shows the arm and the hand (teleop.visuals)


@dataclass
class EnvConfig:
    """Simulation settings.

    Attributes:
        ctrl_dt: Control (and frame) period [s].
        tactile_rate: Tactile sampling rate, at least the control rate and at most 60 Hz [Hz];
            frames carry every sample taken since the previous frame.
        sim_dt: Physics time step [s].
        camera_height: Scene camera image height [px].
        camera_width: Scene camera image width [px].
        camera_pos: Scene camera position, world frame [m]. The default sees the whole arm, the hand at
            its reset height (up to 0.61 m) with 12 cm to spare; the view of datasets recorded before
            2026-12-17 evening, ``(1.1, -0.55, 0.7)`` to ``(0.45, 0.0, 0.2)``, cut the hand off there.
        camera_target: Point the scene camera looks at [m].
        hand_close_time: Time for the hand to go from open to closed [s].
        arm_noise: Std of the random offset added to the arm's home joints on reset [rad].
        render_camera: Render the scene camera (off for fast headless rollouts).
        render_tactile: Render tactile images (off: wrenches only, no rays cast).
        proprio_rate: Joint and wrist samples per second between frames, for raw logs (0: none;
            at most the physics rate) [Hz].
        arm_visual: How the camera shows the Panda: ``"hull"`` (its collision hulls, ~2k faces: fast)
            or ``"mesh"`` (its visual meshes, ~130k faces); see teleop.visuals.
        hand_visual: How the camera shows the Allegro hand: ``"hull"`` (each visual mesh's convex
            hull, ~7k faces: about half the render time of a frame on a CPU renderer) or ``"mesh"``
            (~25k faces; what datasets recorded before 2026-12-21 show, and what they read back as).
        menagerie_root: Optional Menagerie-shaped folder; ``None`` loads through mujoco_menagerie.
    """

    ctrl_dt: float = 1.0 / 30.0
    sim_dt: float = 0.002
    tactile_rate: float = 30.0
    camera_height: int = 192
    camera_width: int = 320
    camera_pos: tuple[float, float, float] = (1.35, -0.6, 0.95)
    camera_target: tuple[float, float, float] = (0.45, 0.0, 0.25)
    hand_close_time: float = 0.6
    arm_noise: float = 0.05
    render_camera: bool = True
    render_tactile: bool = True
    proprio_rate: float = 0.0
    arm_visual: str = "hull"
    hand_visual: str = "hull"
    menagerie_root: Path | None = None
    tactile: TactileConfig = field(default_factory=TactileConfig)
    ik: IKConfig = field(default_factory=IKConfig)

    def __post_init__(self) -> None:
        require(
            self.sim_dt > 0 and self.ctrl_dt >= self.sim_dt,
            f"need 0 < sim_dt <= ctrl_dt, got sim_dt={self.sim_dt}, ctrl_dt={self.ctrl_dt}",
        )
        require(self.camera_height >= 16 and self.camera_width >= 16, "camera must be at least 16x16 px")
        for name in ("camera_pos", "camera_target"):
            value = getattr(self, name)
            require(
                len(value) == 3 and all(math.isfinite(float(v)) for v in value),
                f"{name} must be three finite numbers x y z [m], got {tuple(value)}",
            )
            setattr(self, name, tuple(float(v) for v in value))
        require(self.camera_pos != self.camera_target, "camera_pos and camera_target must differ")
        for name in ("arm_visual", "hand_visual"):
            value = getattr(self, name)
            require(value in VISUALS, f"{name} must be one of {', '.join(VISUALS)}, got {value!r}")
        require(self.hand_close_time > 0, "hand_close_time must be > 0 [s]")
        ctrl_rate = 1.0 / self.ctrl_dt
        require(
            ctrl_rate - 1e-6 <= self.tactile_rate <= 60.0 + 1e-6,
            f"tactile_rate must be in [{ctrl_rate:g}, 60] Hz (control rate .. 60), got {self.tactile_rate}",
        )
        require(
            self.proprio_rate == 0 or ctrl_rate - 1e-6 <= self.proprio_rate <= 1.0 / self.sim_dt + 1e-6,
            f"proprio_rate must be 0 or in [{ctrl_rate:g}, {1.0 / self.sim_dt:g}] Hz, got {self.proprio_rate}",
        )
