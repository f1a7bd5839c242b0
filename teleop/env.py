"""SimEnv: the Panda + Allegro scene with a task; ``reset(seed) -> Frame``, ``step(action) -> Frame``."""

from __future__ import annotations

import copy
import logging
import time
from collections import defaultdict
from dataclasses import dataclass, field

import mujoco
import numpy as np

from teleop import robot as rb
from teleop.action import Action
from teleop.camera import SceneCamera
from teleop.env_config import EnvConfig
from teleop.errors import TeleopError
from teleop.hand import HandController
from teleop.ik import WristController
from teleop.scene import SCENE_CAMERA, add_workspace
from teleop.tactile.schedule import TactileSample, sample_steps
from teleop.tactile.sensor import TactileSensor
from teleop.tasks import Task, load

logger = logging.getLogger(__name__)

__all__ = ["EnvConfig", "Frame", "ProprioSample", "SimEnv", "SimState"]


@dataclass
class ProprioSample:
    """The robot's joint and wrist state at one instant between frames.

    Attributes:
        time: Simulated time since reset [s].
        arm_q: Arm joint positions [rad] ``(7,)``.
        hand_q: Hand joint positions [rad] ``(16,)``.
        wrist_pos: Palm site position [m].
        wrist_quat: Palm site orientation, wxyz.
    """

    time: float
    arm_q: np.ndarray
    hand_q: np.ndarray
    wrist_pos: np.ndarray
    wrist_quat: np.ndarray


@dataclass
class Frame:
    """Everything observed at one control step.

    Attributes:
        index: Control step since reset.
        time: Simulated time since reset [s].
        scene: Scene camera image ``uint8 (H, W, 3)`` (``None`` when not rendered).
        tactile: Latest tactile image per finger ``uint8 (H, W, 3)``.
        tactile_force: Latest per finger (normal, shear_x, shear_y), in finger order [N], ``(12,)``.
        wrist_pos: Palm site position, world frame [m].
        wrist_quat: Palm site orientation, wxyz.
        hand_state: Hand closure state 0..1.
        arm_q: Arm joint positions [rad] ``(7,)``.
        hand_q: Hand joint positions [rad] ``(16,)``.
        env_state: Object poses (position + wxyz quaternion each).
        success: Task predicate in this state.
        fingertip_pos: Tactile site positions, world frame ``(4, 3)`` [m] (privileged, for demonstrators).
        tactile_samples: Every sensor reading since the previous frame, oldest first (the last one is
            ``tactile``/``tactile_force``).
        proprio_samples: Joint/wrist samples since the previous frame at ``EnvConfig.proprio_rate``
            (empty when it is 0).
    """

    index: int
    time: float
    scene: np.ndarray | None
    tactile: dict[str, np.ndarray]
    tactile_force: np.ndarray
    wrist_pos: np.ndarray
    wrist_quat: np.ndarray
    hand_state: float
    arm_q: np.ndarray
    hand_q: np.ndarray
    env_state: np.ndarray
    success: bool
    fingertip_pos: np.ndarray
    tactile_samples: list[TactileSample]
    proprio_samples: list[ProprioSample] = field(default_factory=list)


@dataclass
class SimState:
    """Everything :meth:`SimEnv.restore` needs to continue exactly from a moment of an episode.

    Attributes:
        physics: MuJoCo's integration state (``mj_getState`` with ``mjSTATE_INTEGRATION``).
        arm_q: The IK's own joint solution [rad] (it integrates apart from the physics).
        posture: The IK's posture target [rad].
        wrist_target: The wrist target (position [m], wxyz quaternion) and whether it was clamped.
        hand_state: Hand closure state 0..1.
        task: The task's own state (:meth:`teleop.tasks.Task.snapshot`).
        noise: Each sensor's noise source (generator state and bank).
        step_index: Control steps since reset.
        t0: Simulated time of the reset [s].
    """

    physics: np.ndarray
    arm_q: np.ndarray
    posture: np.ndarray
    wrist_target: tuple[np.ndarray, np.ndarray, bool]
    hand_state: float
    task: dict
    noise: list
    step_index: int
    t0: float


class SimEnv:
    """The simulated robot, scene, sensors and one task.

    Args:
        task: Task name or instance.
        config: Simulation settings.
    """

    def __init__(self, task: str | Task, config: EnvConfig | None = None) -> None:
        self.config = config if config is not None else EnvConfig()
        cfg = self.config
        self.task = load(task) if isinstance(task, str) else task
        spec = rb.build_robot_spec(cfg.menagerie_root, cfg.arm_visual, cfg.hand_visual)
        add_workspace(spec, cfg.camera_pos, cfg.camera_target)
        spec.option.timestep = cfg.sim_dt
        self.task.build(spec)
        self.task.set_contact_options(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.task.bind(self.model)
        m = self.model
        self._arm_qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in rb.ARM_JOINTS])
        self._hand_qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in rb.HAND_JOINTS])
        self._arm_act = np.array([m.actuator(f"actuator{i}").id for i in range(1, 8)])
        self._hand_act = np.array([self._actuator_for(j) for j in rb.HAND_JOINTS])
        self._palm_site = m.site(rb.PALM_SITE).id
        self.fingertips = rb.fingertips()
        self._tip_sites = np.array([m.site(t.site).id for t in self.fingertips])
        hand_ranges = m.jnt_range[[m.joint(j).id for j in rb.HAND_JOINTS]]
        self.hand = HandController(cfg.hand_close_time, hand_ranges[:, 0], hand_ranges[:, 1], self.task.hand_preset)
        self.wrist = WristController(rb.build_ik_spec(cfg.menagerie_root).compile(), cfg.ik)
        self.sensors = [TactileSensor(m, tip, cfg.tactile) for tip in self.fingertips]
        self.camera = SceneCamera(m, SCENE_CAMERA, cfg.camera_height, cfg.camera_width) if cfg.render_camera else None
        self.timings: dict[str, float] = defaultdict(float)
        self._step_index = 0
        self._t0 = 0.0

    def _actuator_for(self, joint: str) -> int:
        jid = self.model.joint(joint).id
        ids = np.flatnonzero(self.model.actuator_trnid[:, 0] == jid)
        if ids.size == 0:
            raise TeleopError(f"No actuator drives hand joint {joint}")
        return int(ids[0])

    @property
    def fingers(self) -> list[str]:
        return [t.finger for t in self.fingertips]

    def reset(self, seed: int) -> Frame:
        """Randomize robot and task from ``seed`` and return the first frame."""
        rng = np.random.default_rng(seed)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q_arm = rb.ARM_HOME + rng.normal(0.0, self.config.arm_noise, size=7)
        d.qpos[self._arm_qadr] = q_arm
        self.hand.reset(0.0)
        d.qpos[self._hand_qadr] = self.hand.targets()
        self.task.reset(m, d, rng)
        d.ctrl[self._arm_act] = q_arm
        d.ctrl[self._hand_act] = self.hand.targets()
        mujoco.mj_forward(m, d)
        self.wrist.reset(q_arm, posture=rb.ARM_HOME)
        for k, sensor in enumerate(self.sensors):
            sensor.reseed(int(rng.integers(2**31)) + k)
        self._step_index = 0
        self._t0 = float(d.time)
        return self._observe([self._sense()])

    def step(self, action: Action | np.ndarray) -> Frame:
        """Apply one control step's action and return the next frame.

        The action runs at float32 precision (an :class:`Action` through :meth:`Action.to_array`), as a
        LeRobot dataset stores it, so the stored actions of a recorded episode replay it exactly.
        """
        values = action.to_array() if isinstance(action, Action) else np.asarray(action, dtype=np.float32)
        action = Action.from_array(values)
        cfg = self.config
        t0 = time.perf_counter()
        self.wrist.apply_delta(action.dpos, action.dquat)
        q_arm = self.wrist.solve(cfg.ctrl_dt)
        t1 = time.perf_counter()
        self.data.ctrl[self._arm_act] = q_arm
        self.data.ctrl[self._hand_act] = self.hand.step(action.hand, cfg.ctrl_dt)
        self.timings["ik"] += t1 - t0
        k = self._step_index
        current = round(k * cfg.ctrl_dt / cfg.sim_dt)
        end = round((k + 1) * cfg.ctrl_dt / cfg.sim_dt)
        samples, proprio = [], []
        tactile_due = set(sample_steps(k, cfg.ctrl_dt, cfg.sim_dt, cfg.tactile_rate))
        proprio_due = set(sample_steps(k, cfg.ctrl_dt, cfg.sim_dt, cfg.proprio_rate)) if cfg.proprio_rate else set()
        for target in sorted(tactile_due | proprio_due | {end}):
            t1 = time.perf_counter()
            if target > current:
                mujoco.mj_step(self.model, self.data, nstep=target - current)
                current = target
            self.timings["physics"] += time.perf_counter() - t1
            if target in tactile_due:
                samples.append(self._sense())
            if target in proprio_due:
                proprio.append(self._proprio())
        if not np.all(np.isfinite(self.data.qpos)):
            raise TeleopError(f"Physics diverged at step {k} (non-finite joint positions)")
        self.task.after_step(self.model, self.data)
        self._step_index += 1
        if not samples:  # cannot happen for rates >= the control rate; kept for safety
            samples.append(self._sense())
        frame = self._observe(samples)
        frame.proprio_samples = proprio
        return frame

    def snapshot(self) -> SimState:
        """The state of the simulation now (physics, controllers, task, sensor noise)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        physics = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, physics, spec)
        w = self.wrist
        return SimState(
            physics=physics,
            arm_q=w.configuration.q.copy(),
            posture=np.asarray(w.posture_task.target_q).copy(),
            wrist_target=(w.target_pos.copy(), w.target_quat.copy(), w.clamped),
            hand_state=self.hand.state,
            task=self.task.snapshot(),
            noise=copy.deepcopy([s.noise for s in self.sensors]),
            step_index=self._step_index,
            t0=self._t0,
        )

    def restore(self, state: SimState, observe: bool = True) -> Frame | None:
        """Continue from ``state`` exactly as the episode did (the same actions give the same frames);
        returns the frame observed there (None with ``observe`` off: no rendering)."""
        mujoco.mj_setState(self.model, self.data, state.physics, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(self.model, self.data)
        w = self.wrist
        w.configuration.update(state.arm_q.copy())
        w.posture_task.set_target(state.posture.copy())
        w.target_pos, w.target_quat, w.clamped = (
            state.wrist_target[0].copy(),
            state.wrist_target[1].copy(),
            state.wrist_target[2],
        )
        self.hand.state = state.hand_state
        self.task.restore(state.task)
        self._step_index, self._t0 = state.step_index, state.t0
        frame = self._observe([self._sense()]) if observe else None
        for sensor, noise in zip(self.sensors, copy.deepcopy(state.noise), strict=True):
            sensor.noise = noise  # after observing: the noise goes on as it did from this moment
        return frame

    def _proprio(self) -> ProprioSample:
        d = self.data
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[self._palm_site])
        return ProprioSample(
            float(d.time - self._t0),
            d.qpos[self._arm_qadr].copy(),
            d.qpos[self._hand_qadr].copy(),
            d.site_xpos[self._palm_site].copy(),
            quat,
        )

    def _sense(self) -> TactileSample:
        """Read all four sensors now."""
        m, d = self.model, self.data
        t0 = time.perf_counter()
        images: dict[str, np.ndarray] = {}
        forces = np.zeros((4, 3), dtype=np.float32)
        for k, sensor in enumerate(self.sensors):
            if self.config.render_tactile:
                images[sensor.tip.finger], forces[k] = sensor.render(m, d)
            else:
                forces[k] = sensor.wrench(m, d)
        self.timings["tactile"] += time.perf_counter() - t0
        return TactileSample(float(d.time - self._t0), images, forces.ravel())

    def _observe(self, samples: list[TactileSample]) -> Frame:
        m, d = self.model, self.data
        t0 = time.perf_counter()
        scene = self.camera.render(d, self.task.decorate_scene) if self.camera is not None else None
        self.timings["render"] += time.perf_counter() - t0
        latest = samples[-1]
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, d.site_xmat[self._palm_site])
        return Frame(
            index=self._step_index,
            time=float(d.time - self._t0),
            scene=scene,
            tactile=latest.images,
            tactile_force=latest.forces,
            wrist_pos=d.site_xpos[self._palm_site].copy(),
            wrist_quat=quat,
            hand_state=self.hand.state,
            arm_q=d.qpos[self._arm_qadr].copy(),
            hand_q=d.qpos[self._hand_qadr].copy(),
            env_state=self.task.environment_state(d),
            success=self.task.success(m, d),
            fingertip_pos=d.site_xpos[self._tip_sites].copy(),
            tactile_samples=samples,
        )

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()
            self.camera = None
