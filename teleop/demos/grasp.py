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
from teleop.tasks.base import up_axis

# Palm site orientation at ARM_HOME (wxyz): palm down, thumb toward +y (tested against FK).
GRASP_QUAT = np.array([-0.5, -0.5, -0.5, 0.5])
# Pinch geometry relative to the wrist, in GRASP_QUAT's orientation, world axes [m]:
# x midway between the thumb and the index/middle pads, z at the pads' centres when closed.
PINCH_X = 0.0245
PINCH_Z = -0.0825
THUMB_FACE_Y = 0.074  # inner face of the open thumb pad; the closed pad sits 4 mm further in
HELD_CLOSURE = 0.8  # a hand closed this far (0 open .. 1 closed) may hold what is between its pads
# normal forces of a firm pinch [N]: the demonstrator holds a cube with 11-33 N on the thumb, 1-13 N on the
# index or the middle; one the thumb presses less has slipped (it goes on slipping as the hand moves)
HELD_THUMB_FORCE = 5.0
HELD_FINGER_FORCE = 1.0
LET_GO = 0.2  # a demonstration started with the hand closed more than this, holding nothing, opens it first
LET_GO_RISE = 0.03  # and backs off upward this far while it opens [m]
HELD_RADIUS = 0.04  # an object whose centre is this near two pinching pads' midpoint is what they hold [m]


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


def fold_turn(angle: float, symmetry: int) -> float:
    """``angle`` folded into the smallest equivalent turn for a ``symmetry``-fold shape [rad]."""
    period = 2 * np.pi / symmetry
    return float((angle + period / 2) % period - period / 2)


def face_yaw(quat: np.ndarray, symmetry: int = 4) -> float:
    """Yaw of a body about world z, folded into the smallest turn for a ``symmetry``-fold shape [rad]."""
    w, x, y, z = (float(v) for v in quat)
    return fold_turn(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)), symmetry)


def squaring_turn(target_quat: np.ndarray, held_quat: np.ndarray, symmetry: int) -> float:
    """The smallest turn about world z that lines a held ``symmetry``-fold object up with its target [rad]."""
    return fold_turn(face_yaw(target_quat, symmetry) - face_yaw(held_quat, symmetry), symmetry)


def _yawed(yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Wrist quaternion and rotation (3x3) of the grasp orientation yawed by ``yaw`` [rad]."""
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    quat, yq = np.zeros(4), np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    mujoco.mju_mulQuat(quat, yq, GRASP_QUAT)
    return quat, rot


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3x3) taking unit vector ``a`` to unit vector ``b``."""
    axis = np.cross(a, b)
    sin, cos = float(np.linalg.norm(axis)), float(np.dot(a, b))
    if sin < 1e-9:
        return np.eye(3)
    k = axis / sin
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sin * skew + (1 - cos) * skew @ skew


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
    carry_speed = 0.2  # [m/s]
    release_steps: tuple[float, ...] = (0.6,)  # hand commands while letting go, in order
    release_hold = 0.5  # time at each release step [s]
    release_shift = 0.022  # let go this far to the thumb side: the object rolls off the thumb pad [m]
    straighten = False  # after lifting, turn the wrist so the object's z axis is vertical

    @abc.abstractmethod
    def grasp(self, frame: Frame) -> GraspPlan:
        """How to take the object, from the first frame."""

    @abc.abstractmethod
    def place(self, frame: Frame) -> np.ndarray:
        """Where the held point (see :meth:`held_point`) should be at release [m]."""

    def place_turn(self, frame: Frame) -> float:
        """Turn about world z to give the held object before placing it [rad]; 0 by default."""
        return 0.0

    def held_point(self, frame: Frame) -> np.ndarray:
        """The point of the object that :meth:`place` aims; by default its position [m]."""
        return frame.env_state[7 * self._grasp.obj : 7 * self._grasp.obj + 3].astype(np.float64)

    def holds(self, frame: Frame, g: GraspPlan) -> bool:
        """Whether the hand already holds the object (a demonstration started mid-task): the hand closed
        (``HELD_CLOSURE`` or more), the thumb's pad pressed with ``HELD_THUMB_FORCE`` or more and the
        index's or the middle's with ``HELD_FINGER_FORCE``, and the object's centre within
        ``HELD_RADIUS`` of the midpoint of the thumb's and such a finger's pads (privileged state and
        touch, as the teleoperator sees and feels it)."""
        normal = frame.tactile_force[0::3]  # (4,) per finger, in FINGERS' order: thumb, index, middle, ring
        if frame.hand_state < HELD_CLOSURE or normal[0] < HELD_THUMB_FORCE:
            return False
        tips = frame.fingertip_pos.astype(np.float64)
        centre = frame.env_state[7 * g.obj : 7 * g.obj + 3].astype(np.float64)
        return any(
            normal[f] >= HELD_FINGER_FORCE and np.linalg.norm(centre - 0.5 * (tips[0] + tips[f])) < HELD_RADIUS
            for f in (1, 2)
        )

    def plan(self, frame: Frame) -> list[Waypoint]:
        g = self.grasp(frame)
        self._grasp = g
        self._above_index = -1
        self.target = np.zeros(3)
        self._offset = np.zeros(3)
        self._look_index = -1
        up = np.array([0.0, 0.0, 1.0])
        if self.holds(frame, g):  # started with the object in hand: lift it, then place it from there
            self._lift_index = 0
            self._quat = frame.wrist_quat.astype(np.float64).copy()
            lift = frame.wrist_pos.astype(np.float64) + self.lift_height * up
            return [Waypoint(lift, self._quat, 1.0, speed=0.12, hold=0.2, phase="lift")]
        if frame.hand_state > LET_GO:  # a closed hand that holds nothing: let go, back off, then look again
            self._look_index, self._lift_index = 0, 4
            rise = frame.wrist_pos.astype(np.float64) + LET_GO_RISE * up
            return [Waypoint(rise, frame.wrist_quat.astype(np.float64), 0.0, speed=0.05, hold=0.6, phase="let_go")]
        self._lift_index = 3
        return self._pick(g)

    def _pick(self, g: GraspPlan) -> list[Waypoint]:
        """Approach, descend, pinch and lift the object ``g`` names, from above."""
        rng, up = self.rng, np.array([0.0, 0.0, 1.0])
        self._quat, rot = _yawed(g.yaw)
        centre = g.centre + rot @ np.array([rng.normal(0.0, 0.002), rng.normal(0.0, 0.002), 0.0])
        if self.mode == "miss":
            centre = centre + np.array([0.0, 0.0, rng.uniform(0.04, 0.05)])
        wrist = wrist_for_grasp(centre, g.width, g.yaw)
        q = self._quat
        return [
            Waypoint(wrist + self.approach_height * up, q, 0.0, speed=0.3, hold=0.2, phase="approach"),
            Waypoint(wrist, q, 0.0, speed=0.1, hold=0.2, phase="descend"),
            Waypoint(wrist, q, 1.0, speed=0.1, hold=0.8, phase="grasp"),
            Waypoint(wrist + self.lift_height * up, q, 1.0, speed=0.12, hold=0.2, phase="lift"),
        ]

    def reached(self, frame: Frame, index: int) -> None:
        if index == self._look_index:  # let go: take the object from where it has come to rest
            self._grasp = self.grasp(frame)
            self.waypoints[index + 1 :] = self._pick(self._grasp)
        elif index == self._lift_index:  # lifted: plan the carry from where the object sits in the hand
            self._plan_place(frame, index)
        elif index == self._above_index and self.straighten:  # above the target: look again
            offset, q = self._aim(frame, self.cursor[1], 0.0)
            if np.linalg.norm(offset - self._offset) < 0.03:  # (unless it has slipped out of the hand)
                self.waypoints[index + 1 :] = self.at_target(offset, q)

    def _aim(self, frame: Frame, quat: np.ndarray, turn: float) -> tuple[np.ndarray, np.ndarray]:
        """Held point relative to the commanded wrist, and the wrist orientation, after the corrections."""
        offset = self.held_point(frame) - self.cursor[0]
        q = quat.copy()
        if self.straighten:  # turn the wrist so the held object's axis is vertical again
            obj = frame.env_state[7 * self._grasp.obj : 7 * self._grasp.obj + 7].astype(np.float64)
            corr = _rotation_between(up_axis(obj[3:7]), np.array([0.0, 0.0, 1.0]))
            offset = corr @ offset
            cq = np.zeros(4)
            mujoco.mju_mat2Quat(cq, corr.ravel())
            mujoco.mju_mulQuat(q, cq, quat)
        if turn:  # and about world z, to line the object up with where it goes
            _, rz = _yawed(turn)
            offset = rz @ offset
            qz, q0 = np.array([np.cos(turn / 2), 0.0, 0.0, np.sin(turn / 2)]), q.copy()
            mujoco.mju_mulQuat(q, qz, q0)
        return offset, q

    def _plan_place(self, frame: Frame, index: int) -> None:
        cursor, _ = self.cursor
        offset, q = self._aim(frame, self._quat, self.place_turn(frame))
        self._offset = offset
        target = self.place(frame).astype(np.float64)
        if self.mode == "misalign":
            angle = self.rng.uniform(-np.pi, np.pi)
            target = target + self.misalign_offset * np.array([np.cos(angle), np.sin(angle), 0.0])
        target[:2] += self.rng.normal(0.0, 0.0015, size=2)
        _, rot = _yawed(self._grasp.yaw)
        self.target = target + rot @ np.array([0.0, self.release_shift, 0.0])  # it rolls off the thumb this far
        above = self.target - offset + np.array([0.0, 0.0, self.carry_clearance])
        carry = np.array([*above[:2], max(above[2], cursor[2])])
        place = [
            Waypoint(carry, q, 1.0, speed=self.carry_speed, hold=0.3, phase="carry"),
            Waypoint(above, q, 1.0, speed=0.1, hold=0.3, phase="align"),
        ]
        self._above_index = index + len(place)
        place += self.at_target(offset, q)
        if self.mode == "drop":  # the grip gives way halfway to the target
            midway = 0.5 * (cursor + carry)
            place = [
                Waypoint(midway, q, 1.0, speed=0.2, phase="carry"),
                Waypoint(midway, q, 0.0, speed=0.2, hold=0.8, phase="drop"),
                Waypoint(midway + np.array([0.0, 0.0, 0.08]), q, 0.0, speed=0.1, hold=0.3, phase="retreat"),
            ]
        self.waypoints[index + 1 :] = place

    def at_target(self, offset: np.ndarray, q: np.ndarray) -> list[Waypoint]:
        """From above the target: lower the held point onto it, let go gently, back off upward.

        Args:
            offset: Held point relative to the commanded wrist [m].
            q: Wrist orientation to keep, wxyz.
        """
        up = np.array([0.0, 0.0, 1.0])
        release = self.target - offset + self.release_clearance * up
        return [
            Waypoint(release, q, 1.0, speed=self.place_speed, hold=0.3, phase="lower"),
            # open part way, back off upward, then open fully
            *[Waypoint(release, q, h, speed=0.1, hold=self.release_hold, phase="release") for h in self.release_steps],
            Waypoint(release + 0.05 * up, q, self.release_steps[-1], speed=0.05, hold=0.1, phase="retreat"),
            Waypoint(release + 0.1 * up, q, 0.0, speed=0.1, hold=0.3, phase="retreat"),
        ]
