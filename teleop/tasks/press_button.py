"""Press button: reach a spring-loaded button and press it past its click point."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.config import require
from teleop.tasks.base import PlanningEpisode, Task, TaskConfig


@dataclass
class PressButtonConfig(TaskConfig):
    """Press-button task settings.

    Attributes:
        housing_half: Half-extents of the fixed housing box [m].
        cap_radius: Radius of the button cap [m].
        cap_half_height: Half-height of the cap [m].
        travel: Full travel of the cap [m].
        click: Travel at which the button clicks [m].
        stiffness: Return spring of the cap [N/m].
        x_range: Range of the button's distance in front of the base [m].
        y_range: Lateral range [m].
    """

    housing_half: tuple[float, float, float] = (0.065, 0.065, 0.025)
    cap_radius: float = 0.018
    cap_half_height: float = 0.01
    travel: float = 0.012
    click: float = 0.006
    stiffness: float = 300.0
    x_range: tuple[float, float] = (0.50, 0.60)
    y_range: tuple[float, float] = (-0.10, 0.10)

    def __post_init__(self) -> None:
        super().__post_init__()
        require(0 < self.click < self.travel, f"need 0 < click < travel, got click={self.click}, travel={self.travel}")
        require(self.stiffness > 0, "stiffness must be > 0 [N/m]")


class PressButtonTask(Task):
    name = "press_button"
    description = "Reach a spring-loaded button and press it past its click point."
    instruction = "Press the red button."
    # reach button: start directly above it, as the paper does
    planning = PlanningEpisode(start="press", subgoals=("press",))
    object_names = ("button_cap",)

    config: PressButtonConfig

    @classmethod
    def default_config(cls) -> PressButtonConfig:
        return PressButtonConfig()

    def build(self, spec: mujoco.MjSpec) -> None:
        cfg = self.config
        hx, hy, hz = cfg.housing_half
        housing = spec.worldbody.add_body(name="button_housing", pos=[0.55, 0.0, hz])
        housing.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[hx, hy, hz], rgba=[0.25, 0.25, 0.3, 1])
        cap = housing.add_body(name="button_cap", pos=[0.0, 0.0, hz + cfg.cap_half_height])
        joint = cap.add_joint(
            name="button_press", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1], range=[-cfg.travel, 0.0]
        )
        joint.stiffness[0] = cfg.stiffness
        joint.damping[0] = 2.0
        cap.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[cfg.cap_radius, cfg.cap_half_height, 0],
            mass=0.02,
            rgba=[0.85, 0.1, 0.1, 1],
        )
        spec.add_exclude(bodyname1="button_housing", bodyname2="button_cap")
        self._clicked = False

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        self._housing = model.body("button_housing").id
        self._joint_adr = int(model.jnt_qposadr[model.joint("button_press").id])
        self._clicked = False

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        cfg = self.config
        model.body_pos[self._housing] = [rng.uniform(*cfg.x_range), rng.uniform(*cfg.y_range), cfg.housing_half[2]]
        data.qpos[self._joint_adr] = 0.0
        self._clicked = False

    def press_depth(self, data: mujoco.MjData) -> float:
        """How far the cap is pressed in [m]."""
        return float(-data.qpos[self._joint_adr])

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        """Latched: true from the first frame the cap travels past its click point."""
        self._clicked = self._clicked or self.press_depth(data) >= self.config.click
        return self._clicked
