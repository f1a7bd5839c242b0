"""The imaged surface of a Digit-360-like fingertip: an equidistant fisheye over the whole dome.

The inner camera sits at the sensor site (on the capsule axis) and looks along the finger toward its
tip (site +x). A pixel at distance ``rho`` [px] from the image centre looks at ``theta = rho / f``
from that axis (equidistant projection, ``f = (min(H, W) / 2) / (fov / 2)``): the tip is the image
centre, the pad side (site +z) the upper half, site +y the right (as a gel sensor's image reads: the
contact as seen from outside, so on the pad rows run toward the tip and columns across, as on the
``pad`` sensor). The ray leaves the fingertip capsule at one surface point; that pixel-to-surface
map, :func:`surface_map`, is exact for the capsule (the cap and the cylinder). Pixels outside the
image circle see nothing. With the default 270 deg field of view the image covers every point of
the fingertip up to 135 deg from its tip axis: the whole distal cap, both sides, the nail and the
pad of the cylindrical part; contacts beyond it (the proximal end, at the joint) are outside the
sensor and :func:`sensed` tells them apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop.robot import Fingertip
from teleop.tactile.config import TactileConfig
from teleop.tactile.geometry import PadRays, capsule_exit_distance


@dataclass(frozen=True)
class DomeGeometry:
    """Where each pixel of one sensor looks, in the sensor frame.

    Attributes:
        directions: Unit ray direction per pixel ``(H, W, 3)`` (zero outside the image circle).
        points: Surface point per pixel ``(H, W, 3)`` [m] (NaN outside the image circle).
        inside: Pixels inside the image circle ``(H, W)``.
        scale: Surface length of one pixel step along rows and along columns ``(2, H, W)`` [m].
    """

    directions: np.ndarray
    points: np.ndarray
    inside: np.ndarray
    scale: np.ndarray


def fisheye_directions(height: int, width: int, fov_deg: float, offset: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Equidistant fisheye ray directions of an ``height x width`` grid and the in-circle mask.

    Args:
        height: Grid rows.
        width: Grid columns.
        fov_deg: Full field of view across the image circle's diameter [deg].
        offset: Where in each cell the ray passes (0.5: the cell centre).

    Returns:
        ``(H, W, 3)`` unit directions in the sensor frame and the ``(H, W)`` mask of the circle.
    """
    radius = min(height, width) / 2.0
    r = np.arange(height) + offset - height / 2.0
    c = np.arange(width) + offset - width / 2.0
    rr, cc = np.meshgrid(r, c, indexing="ij")
    rho = np.hypot(rr, cc)
    inside = rho <= radius
    theta = rho / radius * np.deg2rad(fov_deg) / 2.0
    s = np.sin(theta) / np.maximum(rho, 1e-12)
    dirs = np.stack([np.cos(theta), s * cc, -s * rr], axis=-1)  # x: the tip axis; +y: columns; +z: up the image
    dirs[~inside] = 0.0
    return dirs, inside


def surface_map(tip: Fingertip, config: TactileConfig) -> DomeGeometry:
    """The pixel-to-surface map of one sensor at full resolution (see the module docstring)."""
    dirs, inside = fisheye_directions(config.height, config.width, config.dome_fov_deg)
    flat = dirs.reshape(-1, 3)
    dist = np.full(flat.shape[0], np.nan)
    dist[inside.ravel()] = capsule_exit_distance(flat[inside.ravel()], tip.radius, tip.half_length)
    points = flat * dist[:, None]
    points = points.reshape(dirs.shape)
    return DomeGeometry(dirs, points, inside, _pixel_scale(points, inside))


def _pixel_scale(points: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Surface length of one pixel step along rows and columns ``(2, H, W)`` [m], filled outside."""
    scale = np.empty((2, *inside.shape))
    for axis in (0, 1):
        step = np.linalg.norm(np.gradient(points, axis=axis), axis=-1)
        fill = np.nanmedian(step[inside])
        scale[axis] = np.where(np.isfinite(step) & inside, step, fill)
    return scale


def dome_rays(tip: Fingertip, config: TactileConfig) -> tuple[PadRays, np.ndarray]:
    """The coarse ray bundle (one ray per ``ray_stride`` cell, only inside the image circle) of a
    dome sensor, and the surface area each coarse cell stands for ``(rows * cols,)`` [m^2] (NaN outside)."""
    rows = max(2, config.height // config.ray_stride)
    cols = max(2, config.width // config.ray_stride)
    # the coarse grid spans the image: the fisheye of a (rows x cols) image with the same field of view
    dirs, inside = fisheye_directions(rows, cols, config.dome_fov_deg)
    flat = dirs.reshape(-1, 3)
    keep = np.flatnonzero(inside.ravel())
    surface = capsule_exit_distance(flat[keep], tip.radius, tip.half_length)
    points = np.full((rows * cols, 3), np.nan)
    points[keep] = flat[keep] * surface[:, None]
    grid = points.reshape(rows, cols, 3)
    d_r, d_c = np.gradient(grid, axis=0), np.gradient(grid, axis=1)
    area = np.linalg.norm(np.cross(d_r, d_c), axis=-1).reshape(-1)
    rim = ~np.isfinite(area[keep])  # rim cells miss a neighbour: the median cell
    area[keep[rim]] = np.nanmedian(area[keep])
    full = surface_map(tip, config)
    pixel = (float(np.median(full.scale[0][full.inside])), float(np.median(full.scale[1][full.inside])))
    return PadRays(flat[keep], surface, (rows, cols), pixel, keep), area


def sensed(points_site: np.ndarray, fov_deg: float) -> np.ndarray:
    """Which points (sensor frame, ``(N, 3)`` [m]) lie within the dome's field of view."""
    norm = np.linalg.norm(points_site, axis=1)
    cos = points_site[:, 0] / np.maximum(norm, 1e-12)
    return cos >= np.cos(np.deg2rad(fov_deg) / 2.0)
