"""Per-fingertip contact wrench from MuJoCo's contact forces, in the sensor frame."""

from __future__ import annotations

import mujoco
import numpy as np


def contact_force_world(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> tuple[np.ndarray, int]:
    """Total force other geoms exert on ``geoms`` (a boolean mask over geom ids), world frame [N].

    Returns:
        The force and the number of contacts that contributed.
    """
    total = np.zeros(3)
    ncon = data.ncon
    if ncon == 0:
        return total, 0
    pairs = data.contact.geom[:ncon]
    mine1 = geoms[pairs[:, 0]]
    mine2 = geoms[pairs[:, 1]]
    idx = np.flatnonzero(mine1 ^ mine2)  # contacts between this fingertip and something else
    result = np.zeros(6)
    for i in idx:
        mujoco.mj_contactForce(model, data, int(i), result)
        frame = data.contact.frame[i].reshape(3, 3)
        force_on_geom2 = frame.T @ result[:3]  # the normal (row 0) points from geom1 to geom2
        total += force_on_geom2 if mine2[i] else -force_on_geom2
    return total, len(idx)


def sensor_wrench(force_world: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(normal, shear_x, shear_y) [N]: normal > 0 presses into the pad (against the site's +z)."""
    local = rot.T @ force_world
    return np.array([-local[2], local[0], local[1]])
