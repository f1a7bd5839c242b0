"""Scripted pick and place with the pinch grasp: the building block of every grasping task.

The wrist keeps the home orientation (palm down), optionally yawed about world z. The pinch closes
index and middle toward an almost fixed thumb along the hand's lateral axis, so an object is
approached with one side just inside the thumb pad and is pushed against it. Once lifted, the
demonstrator looks at where the object actually sits in the hand (privileged state, as a
teleoperator would by eye) and plans the place from that offset.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.demos.base import Demonstrator, Waypoint
from teleop.env import Frame

# Palm site orientation at ARM_HOME (wxyz): palm down, thumb toward +y (tested against FK).
GRASP_QUAT = np.array([-0.5, -0.5, -0.5, 0.5])
# Pinch geometry relative to the wrist, in GRASP_QUAT's orientation, world axes [m]:
# x midway between the thumb and the index/middle pads, z at the pads' centres when closed.
PINCH_X = 0.0245
PINCH_Z = -0.0825
THUMB_FACE_Y = 0.074  # inner face of the open thumb pad; the closed pad sits 4 mm further in


@dataclass(frozen=True)
class GraspPlan:
    """Where and how to take the object.

    Attributes:
        obj: Index of the object in ``environment_state`` (7 numbers per object).
        centre: World point the pads should close on [m].
        width: Extent of the object between the pads (along the hand's lateral axis) [m].
        yaw: Wrist yaw about world z, relative to the home orientation [rad].
    """

    obj: int
    centre: np.ndarray
    width: float
    yaw: float = 0.0


def face_yaw(quat: np.ndarray, symmetry: int = 4) -> float:
    """Yaw of a body about world z, folded into the smallest turn for a ``symmetry``-fold shape [rad]."""
    w, x, y, z = (float(v) for v in quat)
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    period = 2 * np.pi / symmetry
    return float((yaw + period / 2) % period - period / 2)


def _yawed(yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Wrist quaternion and rotation (3x3) of the grasp orientation yawed by ``yaw`` [rad]."""
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    quat, yq = np.zeros(4), np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    mujoco.mju_mulQuat(quat, yq, GRASP_QUAT)
    return quat, rot


def wrist_for_grasp(centre: np.ndarray, width: float, yaw: float = 0.0) -> np.ndarray:
    """Wrist position that puts the pads around ``centre``, one face just inside the thumb [m]."""
    _, rot = _yawed(yaw)
    return centre - rot @ np.array([PINCH_X, THUMB_FACE_Y - width / 2 - 0.003, PINCH_Z])


class PickPlaceDemonstrator(Demonstrator):
    """Approach, pinch, lift, carry, lower, open, retreat; subclasses say what and where.

    Generic failure modes (a subclass lists the ones it uses in ``failure_modes``): ``miss``
    (misjudges depth and closes the pinch above the object), ``drop`` (the grip opens halfway
    through the carry), ``misalign`` (places ``misalign_offset`` off target).
    """

    approach_height = 0.08  # above the grasp, before descending [m]
    lift_height = 0.1  # lift after closing [m]
    carry_clearance = 0.06  # height of the object above its place point while carrying [m]
    release_clearance = -0.004  # height of the object above its place point when opening (< 0: pressed down) [m]
    misalign_offset = 0.03  # [m]
    place_speed = 0.06  # lowering speed onto the place point [m/s]
    release_steps: tuple[float, ...] = (0.6,)  # hand commands while letting go, in order
    release_hold = 0.5  # time at each release step [s]
    release_shift = 0.022  # let go this far to the thumb side: the object rolls off the thumb pad [m]

    @abc.abstractmethod
    def grasp(self, frame: Frame) -> GraspPlan:
        """How to take the object, from the first frame."""

    @abc.abstractmethod
    def place(self, frame: Frame) -> np.ndarray:
        """Where the object's position (its ``environment_state`` entry) should be at release [m]."""

    def plan(self, frame: Frame) -> list[Waypoint]:
        rng = self.rng
        g = self.grasp(frame)
        self._grasp = g
        self._quat, rot = _yawed(g.yaw)
        centre = g.centre + rot @ np.array([rng.normal(0.0, 0.002), rng.normal(0.0, 0.002), 0.0])
        if self.mode == "miss":
            centre = centre + np.array([0.0, 0.0, rng.uniform(0.04, 0.05)])
        wrist = wrist_for_grasp(centre, g.width, g.yaw)
        q, up = self._quat, np.array([0.0, 0.0, 1.0])
        return [
            Waypoint(wrist + self.approach_height * up, q, 0.0, speed=0.3, hold=0.2),
            Waypoint(wrist, q, 0.0, speed=0.1, hold=0.2),
            Waypoint(wrist, q, 1.0, speed=0.1, hold=0.8),
            Waypoint(wrist + self.lift_height * up, q, 1.0, speed=0.12, hold=0.2),
        ]

    def reached(self, frame: Frame, index: int) -> None:
        if index != 3:
            return
        # Lifted: plan the place from where the object sits relative to the commanded wrist.
        obj = frame.env_state[7 * self._grasp.obj : 7 * self._grasp.obj + 3].astype(np.float64)
        cursor, _ = self.cursor
        offset = obj - cursor
        target = self.place(frame).astype(np.float64)
        if self.mode == "misalign":
            angle = self.rng.uniform(-np.pi, np.pi)
            target = target + self.misalign_offset * np.array([np.cos(angle), np.sin(angle), 0.0])
        target[:2] += self.rng.normal(0.0, 0.0015, size=2)
        _, rot = _yawed(self._grasp.yaw)
        target += rot @ np.array([0.0, self.release_shift, 0.0])  # it will roll off the thumb this far
        q, up = self._quat, np.array([0.0, 0.0, 1.0])
        above = target - offset + self.carry_clearance * up
        carry_z = max(above[2], cursor[2])
        release = target - offset + self.release_clearance * up
        place = [
            Waypoint(np.array([*above[:2], carry_z]), q, 1.0, speed=0.2, hold=0.3),
            Waypoint(above, q, 1.0, speed=0.1, hold=0.3),
            Waypoint(release, q, 1.0, speed=self.place_speed, hold=0.3),
            # let go gently: open in steps, back off upward half open, then open fully
            *[Waypoint(release, q, h, speed=0.1, hold=self.release_hold) for h in self.release_steps],
            Waypoint(release + 0.05 * up, q, self.release_steps[-1], speed=0.05, hold=0.1),
            Waypoint(release + 0.1 * up, q, 0.0, speed=0.1, hold=0.3),
        ]
        if self.mode == "drop":  # the grip gives way halfway to the target
            midway = 0.5 * (cursor + np.array([*above[:2], carry_z]))
            place = [Waypoint(midway, q, 1.0, speed=0.2), Waypoint(midway, q, 0.0, speed=0.2, hold=0.8), place[-1]]
            place[-1] = Waypoint(midway + 0.08 * up, q, 0.0, speed=0.1, hold=0.3)
        self.waypoints[index + 1 :] = place
