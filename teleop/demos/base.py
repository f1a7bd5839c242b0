"""The interface action sources share (devices and demonstrators), and a waypoint follower."""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Protocol

import mujoco
import numpy as np

from teleop.action import Action
from teleop.env import Frame
from teleop.errors import InvalidName

DONE = "done"  # the phase of a demonstrator that has finished


class ActionSource(Protocol):
    """Anything that drives the robot: ``reset`` once per episode, ``act`` per frame (None ends)."""

    def reset(self, frame: Frame) -> None: ...

    def act(self, frame: Frame) -> Action | None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class Waypoint:
    """A wrist target to move to, then hold.

    Attributes:
        pos: Wrist position, world frame [m].
        quat: Wrist orientation, wxyz.
        hand: Hand command during the segment, 0..1.
        speed: Translation speed toward the waypoint [m/s].
        hold: Time to stay once reached [s].
        phase: The part of the task this segment belongs to (``approach``, ``contact``, ``push``, ...);
            consecutive waypoints may share one. Tasks name their planning subgoals by these.
    """

    pos: np.ndarray
    quat: np.ndarray
    hand: float
    speed: float
    hold: float = 0.0
    phase: str = ""


def quat_error_axis_angle(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking ``current`` to ``target`` (both wxyz) [rad]."""
    inv = np.array([current[0], -current[1], -current[2], -current[3]])
    diff = np.zeros(4)
    mujoco.mju_mulQuat(diff, target, inv)
    if diff[0] < 0:
        diff = -diff
    vel = np.zeros(3)
    mujoco.mju_quat2Vel(vel, diff, 1.0)
    return vel


def axis_angle_quat(rotvec: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, rotvec / angle, angle)
    return quat


class Demonstrator(abc.ABC):
    """A scripted teleoperator: plans waypoints at reset, then emits bounded 8-D deltas toward them.

    Human-like variation comes from the episode rng: speed scaling, short pauses, path noise.

    Args:
        mode: ``"success"`` or one of the subclass's ``failure_modes``.
        ctrl_dt: Control period [s].
        seed: Seed of the variation.
    """

    failure_modes: tuple[str, ...] = ()
    max_rot_speed = 1.5  # [rad/s]

    def __init__(self, mode: str = "success", ctrl_dt: float = 1.0 / 30.0, seed: int = 0) -> None:
        valid = ("success", *self.failure_modes)
        if mode not in valid:
            raise InvalidName("demonstrator mode", mode, valid)
        self.mode = mode
        self.ctrl_dt = ctrl_dt
        self.rng = np.random.default_rng(seed)
        self.waypoints: list[Waypoint] = []
        self._cursor_pos: np.ndarray = np.zeros(3)
        self._cursor_quat = np.array([1.0, 0.0, 0.0, 0.0])
        self._index = 0
        self._held = 0.0
        self._pause = 0.0
        self._speed_scale = 1.0

    @classmethod
    def modes(cls) -> tuple[str, ...]:
        return ("success", *cls.failure_modes)

    @abc.abstractmethod
    def plan(self, frame: Frame) -> list[Waypoint]:
        """Waypoints for this episode, from the first frame (privileged object poses allowed)."""

    def reached(self, frame: Frame, index: int) -> None:
        """Called when waypoint ``index`` is done; may rewrite the waypoints after it (closed-loop plans)."""
        return None

    @property
    def phase(self) -> str:
        """The phase of the segment under way (``done`` once the last waypoint is reached)."""
        return self.waypoints[self._index].phase if self._index < len(self.waypoints) else DONE

    @property
    def cursor(self) -> tuple[np.ndarray, np.ndarray]:
        """The commanded wrist pose (position [m], wxyz quaternion) the deltas have built up to."""
        return self._cursor_pos.copy(), self._cursor_quat.copy()

    def reset(self, frame: Frame) -> None:
        self._cursor_pos = frame.wrist_pos.astype(np.float64).copy()
        self._cursor_quat = frame.wrist_quat.astype(np.float64).copy()
        self._index = 0
        self._held = 0.0
        self._pause = 0.0
        self._speed_scale = float(self.rng.uniform(0.85, 1.15))
        self.waypoints = self.plan(frame)

    def act(self, frame: Frame) -> Action | None:
        if self._index >= len(self.waypoints):
            return None
        wp = self.waypoints[self._index]
        if self._pause > 0:
            self._pause -= self.ctrl_dt
            return Action.hold(wp.hand)
        step_len = wp.speed * self._speed_scale * self.ctrl_dt
        to_go = wp.pos - self._cursor_pos
        dist = float(np.linalg.norm(to_go))
        dpos = to_go if dist <= step_len else to_go * (step_len / dist)
        if dist > 2 * step_len:  # path noise, perpendicular wobble while travelling
            dpos = dpos + self.rng.normal(0.0, 0.08 * step_len, size=3)
        rot = quat_error_axis_angle(wp.quat, self._cursor_quat)
        max_rot = self.max_rot_speed * self.ctrl_dt
        angle = float(np.linalg.norm(rot))
        if angle > max_rot:
            rot *= max_rot / angle
        dquat = axis_angle_quat(rot)
        self._cursor_pos = self._cursor_pos + dpos
        new_quat = np.zeros(4)
        mujoco.mju_mulQuat(new_quat, dquat, self._cursor_quat)
        self._cursor_quat = new_quat
        if dist <= step_len and angle <= max_rot:
            self._held += self.ctrl_dt
            if self._held >= wp.hold:
                self._index += 1
                self._held = 0.0
                self.reached(frame, self._index - 1)
                if self.rng.random() < 0.15:  # an occasional short hesitation between segments
                    self._pause = float(self.rng.uniform(0.1, 0.4))
        return Action(dpos=dpos, dquat=dquat, hand=wp.hand)

    def close(self) -> None:
        return None
