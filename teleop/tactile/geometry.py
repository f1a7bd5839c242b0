"""Indentation of the gel from the scene geometry: rays from the inner camera through the pad."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.robot import Fingertip
from teleop.tactile.config import TactileConfig


@dataclass(frozen=True)
class PadRays:
    """Ray bundle of one sensor, at the coarse ray resolution.

    Attributes:
        directions: Unit ray directions in the sensor frame, ``(N, 3)``.
        surface: Distance from the camera to the undeformed pad surface along each ray, ``(N,)`` [m].
        shape: Coarse grid shape ``(rows, cols)``.
        pixel_size: Approximate pad length of one full-resolution pixel, (along, across) [m].
        index: Flat index of each ray in the ``shape`` grid (``None``: every cell has its ray, in order).
    """

    directions: np.ndarray
    surface: np.ndarray
    shape: tuple[int, int]
    pixel_size: tuple[float, float]
    index: np.ndarray | None = None


def capsule_exit_distance(directions: np.ndarray, radius: float, half_length: float) -> np.ndarray:
    """Distance from a capsule's centre to its surface along unit ``directions`` (axis = x) [m]."""
    radial = np.sqrt(directions[:, 1] ** 2 + directions[:, 2] ** 2)
    t_cyl = radius / np.maximum(radial, 1e-12)
    on_cylinder = np.abs(t_cyl * directions[:, 0]) <= half_length
    proj = np.abs(directions[:, 0]) * half_length  # u . c for the cap centre on the ray's side
    t_cap = proj + np.sqrt(proj**2 - half_length**2 + radius**2)
    return np.where(on_cylinder, t_cyl, t_cap)


def pad_rays(tip: Fingertip, config: TactileConfig) -> PadRays:
    """Pinhole-camera rays over the pad: pixel (row, col) -> direction tilted (along, across)."""
    rows = max(2, config.height // config.ray_stride)
    cols = max(2, config.width // config.ray_stride)
    lo, hi = np.deg2rad(config.fov_along_deg)
    across = np.deg2rad(config.fov_across_deg)
    tan_along = np.tan(np.linspace(lo, hi, rows))
    tan_across = np.tan(np.linspace(-across, across, cols))
    ta, tc = np.meshgrid(tan_along, tan_across, indexing="ij")
    dirs = np.stack([ta, tc, np.ones_like(ta)], axis=-1).reshape(-1, 3)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    surface = capsule_exit_distance(dirs, tip.radius, tip.half_length)
    along = tip.radius * (hi - lo) / config.height
    across_px = tip.radius * 2 * across / config.width
    return PadRays(dirs, surface, (rows, cols), (along, across_px))


class RayCaster:
    """Casts a sensor's rays into the scene, ignoring the finger's own geoms.

    Args:
        model: Compiled model.
        body_id: Fingertip body (excluded by MuJoCo).
        own_geoms: Geom ids of the finger itself, whose hits are discarded.
        rays: The sensor's ray bundle.
        geom_groups: Geom groups the rays may hit.
        cutoff: Longest ray [m].
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        body_id: int,
        own_geoms: np.ndarray,
        rays: PadRays,
        geom_groups: np.ndarray,
        cutoff: float,
    ) -> None:
        self.body_id = body_id
        self.rays = rays
        self.groups = geom_groups
        self.cutoff = cutoff
        self.own = np.zeros(model.ngeom + 1, dtype=bool)  # last slot: "no hit" (-1)
        self.own[own_geoms] = True
        n = rays.directions.shape[0]
        self._geomid = np.zeros(n, dtype=np.int32)
        self._dist = np.zeros(n, dtype=np.float64)

    def gaps(self, model: mujoco.MjModel, data: mujoco.MjData, origin: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Distance from the undeformed pad surface to the nearest object along each ray [m].

        Negative where the object has penetrated the pad; ``inf`` where nothing is within reach.
        """
        world_dirs = np.ascontiguousarray(self.rays.directions @ rot.T)
        n = world_dirs.shape[0]
        mujoco.mj_multiRay(
            model,
            data,
            np.ascontiguousarray(origin, dtype=np.float64),
            world_dirs.ravel(),
            self.groups,
            True,
            self.body_id,
            self._geomid,
            self._dist,
            None,
            n,
            self.cutoff,
        )
        hit = (self._geomid >= 0) & ~self.own[self._geomid]
        gaps = np.where(hit, self._dist - self.rays.surface, np.inf)
        if self.rays.index is None:
            return gaps.reshape(self.rays.shape)
        grid = np.full(self.rays.shape[0] * self.rays.shape[1], np.inf)
        grid[self.rays.index] = gaps
        return grid.reshape(self.rays.shape)
