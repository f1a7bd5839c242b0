"""An indenter bench: one tactile fingertip and an indenter pressed into its pad with a set force.

Used by the property tests, ``vtdata tactile-sheet`` and ``bench/tactile.py``. The pad faces world +z; the
indenter (a sphere, an edge, a corner or a flat face) slides along x/y (stiff position servos) and z (a
force actuator), with gravity off so the pressing force is exactly the commanded one.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.errors import InvalidName
from teleop.robot import FINGERS, Fingertip, fingertips
from teleop.tactile.config import TactileConfig
from teleop.tactile.sensor import TactileSensor

INDENTERS = ("sphere", "edge", "corner", "flat")
SPHERE_RADIUS = 0.0025  # [m]: the 5 mm sphere of the sensitivity targets
START_GAP = 0.00002  # [m]: the indenter starts this far above the surface (a light force still arrives)


def _indenter_geom(body: mujoco.MjsBody, shape: str, sphere_radius: float = SPHERE_RADIUS) -> float:
    """Add the indenter geom; return the height of its lowest point below the body origin [m]."""
    box = mujoco.mjtGeom.mjGEOM_BOX
    if shape == "sphere":
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[sphere_radius, 0, 0], rgba=[0.8, 0.3, 0.3, 1])
        return sphere_radius
    if shape == "edge":  # a bar whose edge runs across the finger (along y)
        quat = np.zeros(4)
        mujoco.mju_axisAngle2Quat(quat, np.array([0.0, 1.0, 0.0]), np.pi / 4)
        body.add_geom(type=box, size=[0.006, 0.02, 0.006], quat=quat, rgba=[0.3, 0.6, 0.3, 1])
        return 0.006 * np.sqrt(2)
    if shape == "corner":  # a cube standing on a vertex
        q1, q2, quat = np.zeros(4), np.zeros(4), np.zeros(4)
        mujoco.mju_axisAngle2Quat(q1, np.array([1.0, 0.0, 0.0]), np.pi / 4)
        mujoco.mju_axisAngle2Quat(q2, np.array([0.0, 1.0, 0.0]), np.arctan(1 / np.sqrt(2)))
        mujoco.mju_mulQuat(quat, q2, q1)
        body.add_geom(type=box, size=[0.006, 0.006, 0.006], quat=quat, rgba=[0.3, 0.3, 0.8, 1])
        return 0.006 * np.sqrt(3)
    if shape == "flat":
        body.add_geom(type=box, size=[0.03, 0.03, 0.004], rgba=[0.6, 0.6, 0.6, 1])
        return 0.004
    raise InvalidName("indenter", shape, INDENTERS)


@dataclass
class PressResult:
    image: np.ndarray
    wrench: np.ndarray
    indentation: np.ndarray


class IndenterBench:
    """One pad and one indenter.

    Args:
        shape: One of :data:`INDENTERS`.
        config: Sensor parameters.
        seed: Sensor noise seed.
        finger: Whose fingertip geometry the pad has.
        sphere_radius: Radius of the ``sphere`` indenter [m].
    """

    def __init__(
        self,
        shape: str = "sphere",
        config: TactileConfig | None = None,
        seed: int = 0,
        finger: str = "index",
        sphere_radius: float = SPHERE_RADIUS,
    ) -> None:
        if shape not in INDENTERS:
            raise InvalidName("indenter", shape, INDENTERS)
        if finger not in FINGERS:
            raise InvalidName("finger", finger, FINGERS)
        geometry = next(t for t in fingertips() if t.finger == finger)
        self.radius, self.half_length = geometry.radius, geometry.half_length
        spec = mujoco.MjSpec()
        spec.option.timestep = 0.002
        spec.option.gravity = [0.0, 0.0, 0.0]
        mount = spec.worldbody.add_body(name="mount")
        tip = mount.add_body(name="tip")
        tip.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[-self.half_length, 0, 0, self.half_length, 0, 0],
            size=[self.radius, 0, 0],
        )
        tip.add_site(name="tactile")
        # An inner camera along the pad normal (MuJoCo cameras look along their -z): only used to
        # compare ray casting with an offscreen depth render in bench/tactile.py.
        tip.add_camera(name="inner", quat=[0.0, 1.0, 0.0, 0.0], fovy=120.0)
        probe = spec.worldbody.add_body(name="indenter", pos=[0.0, 0.0, self.radius + 0.02])
        for axis, name in (([1, 0, 0], "x"), ([0, 1, 0], "y"), ([0, 0, 1], "z")):
            probe.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, damping=20.0)
        lowest = _indenter_geom(probe, shape, sphere_radius)
        probe.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.001, 0, 0], mass=0.05, contype=0, conaffinity=0)
        for name in ("x", "y"):
            spec.add_actuator(
                name=name,
                target=name,
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                gainprm=[2000] + [0] * 9,
                biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                biasprm=[0, -2000, -60] + [0] * 7,
            )
        spec.add_actuator(name="press", target="z", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.shape = shape
        self._lowest = lowest
        self.config = config if config is not None else TactileConfig()
        self.sensor = TactileSensor(
            self.model, Fingertip(finger, "tip", "tactile", self.radius, self.half_length), self.config, seed=seed
        )

    def press(self, force: float, x: float = 0.0, y: float = 0.0, settle: float = 0.4) -> PressResult:
        """Press with ``force`` [N] at pad position (x along the finger, y across) [m]; render when settled."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:2] = [x, y]
        if force > 0:  # start with the indenter's lowest point just above the pad
            surface = surface_height(x, y, self.radius, self.half_length)
            d.qpos[2] = surface + START_GAP + self._lowest - (self.radius + 0.02)
        d.ctrl[:] = [x, y, -force]
        mujoco.mj_forward(m, d)
        mujoco.mj_step(m, d, nstep=int(settle / m.opt.timestep))
        image, wrench = self.sensor.render(m, d)
        return PressResult(image, wrench, self.sensor.last_indentation.copy())


def surface_height(x: float, y: float, radius: float, half_length: float) -> float:
    """Height of the capsule surface above its axis under (x, y) [m] (for placing the indenter)."""
    dx = max(abs(x) - half_length, 0.0)
    r2 = radius**2 - dx**2 - y**2
    return float(np.sqrt(r2)) if r2 > 0 else 0.0
