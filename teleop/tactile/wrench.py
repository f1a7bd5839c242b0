"""Per-fingertip contact wrench from MuJoCo's contact forces, in the sensor frame."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class ContactForces:
    """Forces other geoms exert on one fingertip, world frame [N].

    Attributes:
        sensed: Sum over the contacts on the imaged surface.
        unsensed: Sum over the contacts outside it (zero for a sensor that images all of its geoms).
        count: Contacts that contributed to ``sensed``.
        normal: Sum of the sensed contacts' normal forces (each pressing into the fingertip) [N].
        normal_vector: Sum of their normal parts as vectors; ``sensed - normal_vector`` is the shear.
    """

    sensed: np.ndarray
    unsensed: np.ndarray
    count: int
    normal: float = 0.0
    normal_vector: np.ndarray | None = None


def contact_forces(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    geoms: np.ndarray,
    origin: np.ndarray | None = None,
    rot: np.ndarray | None = None,
    max_angle_cos: float | None = None,
) -> ContactForces:
    """Forces on ``geoms`` (a boolean mask over geom ids), split by where each contact is.

    Args:
        origin: Sensor position, world frame [m] (with ``rot`` and ``max_angle_cos``).
        rot: Sensor orientation (columns: its axes in the world frame).
        max_angle_cos: A contact is sensed when the angle between the sensor's +x and the contact
            point seen from ``origin`` has at least this cosine; ``None``: every contact is sensed.
    """
    sensed, unsensed, normal_vector = np.zeros(3), np.zeros(3), np.zeros(3)
    ncon = data.ncon
    if ncon == 0:
        return ContactForces(sensed, unsensed, 0, 0.0, normal_vector)
    pairs = data.contact.geom[:ncon]
    mine1 = geoms[pairs[:, 0]]
    mine2 = geoms[pairs[:, 1]]
    idx = np.flatnonzero(mine1 ^ mine2)  # contacts between this fingertip and something else
    result = np.zeros(6)
    count = 0
    normal = 0.0
    for i in idx:
        mujoco.mj_contactForce(model, data, int(i), result)
        frame = data.contact.frame[i].reshape(3, 3)
        force_on_geom2 = frame.T @ result[:3]  # the normal (row 0) points from geom1 to geom2
        force = force_on_geom2 if mine2[i] else -force_on_geom2
        if max_angle_cos is not None and origin is not None and rot is not None:
            local = rot.T @ (data.contact.pos[i] - origin)
            if local[0] < max_angle_cos * float(np.linalg.norm(local)):
                unsensed += force
                continue
        sensed += force
        count += 1
        normal += result[0]
        normal_vector += result[0] * (frame[0] if mine2[i] else -frame[0])
    return ContactForces(sensed, unsensed, count, float(normal), normal_vector)


def sensor_wrench(force_world: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Pad sensor: (normal, shear_x, shear_y) [N]: normal > 0 presses into the pad (against the site's +z)."""
    local = rot.T @ force_world
    return np.array([-local[2], local[0], local[1]])


def dome_wrench(forces: ContactForces, rot: np.ndarray) -> np.ndarray:
    """Dome sensor: (normal, shear_x, shear_y) [N]: the sensed contacts' normal forces (each along its
    own surface normal, into the gel), and the rest of their force along the site's x and y."""
    normal_vector = forces.normal_vector if forces.normal_vector is not None else np.zeros(3)
    shear = rot.T @ (forces.sensed - normal_vector)
    return np.array([forces.normal, shear[0], shear[1]])
